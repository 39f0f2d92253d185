"""The ``off`` tone entry: renders reach the loss as they are."""

from __future__ import annotations

from dataclasses import dataclass

import torch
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

    def set_rows(self, rows: dict[str, Tensor]) -> None:
        if rows:  # rows of a learned correction: they have nothing to set here
            raise ValueError(f"{type(self).__name__} has no per-frame rows (got {sorted(rows)})")

    def gain_bias(self, frame_ids: Tensor) -> tuple[Tensor, Tensor]:
        """Unit gains and zero biases [C, 3]."""
        return torch.ones(len(frame_ids), 3), torch.zeros(len(frame_ids), 3)

    def forward(self, image: Tensor, frame_ids: Tensor) -> Tensor:
        return image
