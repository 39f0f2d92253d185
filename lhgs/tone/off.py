"""The ``off`` tone entry: renders reach the loss as they are."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor, nn

from lhgs.registry import register


@register("tone", "off")
@dataclass(frozen=True)
class NoTone:
    def build(self, n_frames: int) -> nn.Module:
        return IdentityTone()

    def optimizer(self, module: nn.Module, total_steps: int) -> None:
        return None


class IdentityTone(nn.Module):
    def rows(self) -> dict[str, Tensor]:
        return {}

    def forward(self, image: Tensor, frame_ids: Tensor) -> Tensor:
        return image
