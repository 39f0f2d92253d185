"""L_smooth: total variation of the rendered normal map (LighthouseGS §3.2, docs/paper.md §4).

L_smooth = mean_x |N̂(x+1, y) - N̂(x, y)|₁ + mean_y |N̂(x, y+1) - N̂(x, y)|₁, each absolute
difference summed over the 3 channels. The paper's (1/L)·Σ_pixels (|∇x N̂| + |∇y N̂|) with
forward differences; each direction is averaged over the pairs where it exists, so there is
no padding: the last column has no x term and the last row no y term (an image of width 1
has no x term at all). Only pairs whose two pixels are covered (alpha above ``min_alpha``)
count: the renderer writes 0 where nothing was rendered, and a silhouette against that 0 is
not a change of surface orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from lhgs.config import neutral_field, require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.regularizer.masks import COVERAGE_ALPHA, covered, forward_differences, masked_mean, pair_masks
from lhgs.regularizer.pixel_terms_fused import normal_smooth_fused


@register("regularizer", "normal_smooth")
@dataclass(frozen=True)
class NormalSmooth:
    # λ_normal, shared by the three normal terms (LighthouseGS §3.2).
    weight: float = 0.05
    # Pixels at or below this accumulated opacity are skipped (see masks.COVERAGE_ALPHA).
    min_alpha: float = COVERAGE_ALPHA
    # One compiled pass forward and backward (lhgs.regularizer.pixel_terms_fused; ~1e-7 apart).
    fused: bool = neutral_field(False)

    def validate(self) -> None:
        require_non_negative(self, "weight", "min_alpha")

    def needs(self) -> Needs:
        return Needs(normals=True)

    def loss(self, ctx: StepContext) -> Tensor:
        normals = ctx.render.normals  # [C, H, W, 3]
        if self.fused:
            return normal_smooth_fused(normals, covered(ctx.render.alphas, self.min_alpha))
        dx, dy = forward_differences(normals)  # [C, H, W-1, 3], [C, H-1, W, 3]
        mask_x, mask_y = pair_masks(covered(ctx.render.alphas, self.min_alpha))
        return masked_mean(dx.abs().sum(dim=-1), mask_x) + masked_mean(dy.abs().sum(dim=-1), mask_y)
