"""The photometric term L_color = (1 - λ)·L1 + λ·(1 - SSIM) (3DGS; docs/paper.md §4, λ = 0.2).

It compares the tone-corrected render with the captured image. SSIM is kornia's
(``kornia.metrics.ssim``: 11-tap Gaussian window, σ = 1.5, reflect padding, c1 = 0.01²,
c2 = 0.03², eps 1e-12 in the denominator), computed by ``lhgs.eval.metrics.ssim`` with the same window
applied as two dense band matrices (reflect padding folded in) instead of two depthwise convolutions:
the same linear filter, so the map agrees with kornia's to float32 rounding (~1e-6), but
forward+backward at 160x120 costs about 2.5x less CPU time, and the term runs every step.

``fused = true`` computes the same term in one compiled pass forward and backward
(``photometric_fused``), a few times faster again; its sums run in another order, so it is an
option with its own study rather than the default (docs/decisions.md, "Fused loss terms").
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from lhgs.config import neutral_field, require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.eval.metrics.ssim import ssim_map
from lhgs.registry import register
from lhgs.regularizer.photometric_fused import photometric_fused

SSIM_EPS = 1e-12  # kornia's denominator term, kept so both give the same value


@register("regularizer", "photometric")
@dataclass(frozen=True)
class Photometric:
    # L_color is the unweighted base of the loss; the geometric terms are weighted against it.
    weight: float = 1.0
    # Share of D-SSIM in L_color (3DGS and LighthouseGS: 0.8·L1 + 0.2·D-SSIM).
    ssim_lambda: float = 0.2
    # The compiled pass instead of torch ops through autograd (~1e-7 apart; faster).
    fused: bool = neutral_field(False)

    def validate(self) -> None:
        require_non_negative(self, "weight")
        if not 0.0 <= self.ssim_lambda <= 1.0:
            raise ValueError(f"ssim_lambda = {self.ssim_lambda}: must lie in [0, 1]")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        return self.value(ctx.render.image, ctx.target)

    def value(self, image: Tensor, target: Tensor) -> Tensor:
        """The term for renders ``image`` and captures ``target`` [C, H, W, 3] (display colours)."""
        if self.fused:
            return photometric_fused(image, target, self.ssim_lambda, SSIM_EPS)
        l1 = (image - target).abs().mean()
        ssim = ssim_map(image.permute(0, 3, 1, 2), target.permute(0, 3, 1, 2), eps=SSIM_EPS).mean()
        return (1.0 - self.ssim_lambda) * l1 + self.ssim_lambda * (1.0 - ssim)
