"""L_cos = 1 - cos(N̂, N): rendered normals against the monocular prior (docs/paper.md §4).

Averaged over the pixels where both are defined: the render covers the pixel (alpha above
``min_alpha``, see ``masks.COVERAGE_ALPHA``) and the prior has an estimate (non-zero). Both
maps are camera-frame (OpenCV axes) and face the camera, so no sign flip is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from lhgs.config import neutral_field, require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.regularizer.masks import COVERAGE_ALPHA, covered, masked_mean, nonzero_vectors
from lhgs.regularizer.pixel_terms_fused import normal_cos_fused

# Guards the cosine's denominator; real normals are unit length, far above it.
_NORM_EPS = 1e-8


@register("regularizer", "normal_cos")
@dataclass(frozen=True)
class NormalCos:
    # λ_normal, shared by the three normal terms (LighthouseGS §3.2).
    weight: float = 0.05
    # Pixels at or below this accumulated opacity are skipped (see masks.COVERAGE_ALPHA).
    min_alpha: float = COVERAGE_ALPHA
    # One compiled pass forward and backward (lhgs.regularizer.pixel_terms_fused; ~1e-7 apart).
    fused: bool = neutral_field(False)

    def validate(self) -> None:
        require_non_negative(self, "weight", "min_alpha")

    def needs(self) -> Needs:
        return Needs(normals=True, prior_normal=True)

    def loss(self, ctx: StepContext) -> Tensor:
        rendered, prior = ctx.render.normals, ctx.priors.normal  # [C, H, W, 3]
        mask = covered(ctx.render.alphas, self.min_alpha) & nonzero_vectors(prior)  # [C, H, W]
        if self.fused:
            return normal_cos_fused(rendered, prior, mask, _NORM_EPS)
        lengths = (rendered.norm(dim=-1) * prior.norm(dim=-1)).clamp_min(_NORM_EPS)
        cos = (rendered * prior).sum(dim=-1) / lengths  # [C, H, W]
        return masked_mean(1.0 - cos, mask)
