"""L_flat = ‖min(s1, s2, s3)‖₁ (NeuSG; docs/paper.md §4): every Gaussian is pushed towards a flat disc.

The mean over Gaussians of the smallest world-space scale (metres; scales are positive, so
the L1 norm is the plain value). An empty model gives a graph-carrying 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from torch import Tensor

from lhgs.config import require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register


@register("regularizer", "flatness")
@dataclass(frozen=True)
class Flatness:
    # Reads per-Gaussian parameters: only explicit Gaussians (train.config checks the composition).
    models: ClassVar[tuple[str, ...]] = ("gaussians",)
    # The parameters it gives a gradient on every Gaussian, in view or not (visible-only Adam).
    rows_out_of_view: ClassVar[tuple[str, ...]] = ("scales",)
    # λ_normal, shared by the three normal terms (LighthouseGS §3.2).
    weight: float = 0.05

    def validate(self) -> None:
        require_non_negative(self, "weight")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        scales = ctx.model.scales  # [N, 3] metres
        smallest = scales.amin(dim=-1)  # [N]
        return smallest.sum() / max(smallest.numel(), 1)
