"""The ``off`` pose entry: device poses are used as they are."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor, nn

from lhgs.registry import register


@register("pose", "off")
@dataclass(frozen=True)
class NoPose:
    def build(self, n_frames: int) -> nn.Module:
        return FixedPoses()

    def optimizer(self, module: nn.Module, total_steps: int) -> None:
        return None


class FixedPoses(nn.Module):
    def rows(self) -> dict[str, Tensor]:
        return {}

    def set_rows(self, rows: dict[str, Tensor]) -> None:
        if rows:  # rows of a learned correction: they have nothing to set here
            raise ValueError(f"{type(self).__name__} has no per-frame rows (got {sorted(rows)})")

    def forward(self, viewmats: Tensor, frame_ids: Tensor) -> Tensor:
        return viewmats
