"""L_d2n: the rendered depth must lie in the plane of a normal (LighthouseGS Eq. 7, docs/paper.md §4).

The rendered z-depth (metres) is back-projected through the pinhole intrinsics to
camera-frame positions P (pixel centres at col + 0.5, row + 0.5), and

    L_d2n = mean_x |(P(x+1, y) - P(x, y)) · N(x, y)| + mean_y |(P(x, y+1) - P(x, y)) · N(x, y)|,

which is zero exactly when neighbouring points lie in the tangent plane of N. N is the
*estimated* normal (the monocular prior) in the paper's notation; ``normal_source =
"rendered"`` uses the rendered normals instead, which then also receive gradients. Each
direction is averaged over the pairs whose two pixels are covered (alpha above
``min_alpha``) and, for the prior, whose base pixel has a prior estimate; the last column
has no x term and the last row no y term. As in the paper the differences are not divided
by depth, so the term is in metres and, for a given tilt, grows with depth / focal length
(it halves when the resolution doubles). Pinhole cameras only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from lhgs.config import neutral_field, require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.regularizer.masks import (
    COVERAGE_ALPHA,
    covered,
    forward_differences,
    masked_mean,
    nonzero_vectors,
    pair_masks,
)
from lhgs.regularizer.pixel_terms_fused import depth_normal_fused


@register("regularizer", "depth_normal")
@dataclass(frozen=True)
class DepthNormal:
    # λ_d2n (LighthouseGS §3.2).
    weight: float = 0.2
    # Eq. 7's N is the estimated (DSINE) normal; "rendered" is the self-consistency variant.
    normal_source: Literal["prior", "rendered"] = "prior"
    # Pixels at or below this accumulated opacity are skipped (see masks.COVERAGE_ALPHA).
    min_alpha: float = COVERAGE_ALPHA
    # One compiled pass forward and backward (lhgs.regularizer.pixel_terms_fused; ~1e-7 apart).
    fused: bool = neutral_field(False)

    def validate(self) -> None:
        require_non_negative(self, "weight", "min_alpha")
        if self.normal_source not in ("prior", "rendered"):
            raise ValueError(f"normal_source = {self.normal_source!r}: must be 'prior' or 'rendered'")

    def needs(self) -> Needs:
        prior = self.normal_source == "prior"
        return Needs(depth=True, normals=not prior, prior_normal=prior)

    def loss(self, ctx: StepContext) -> Tensor:
        depth = ctx.render.depth  # [C, H, W, 1] metres
        mask = covered(ctx.render.alphas, self.min_alpha)  # [C, H, W]
        if self.normal_source == "prior":
            normals = ctx.priors.normal  # [C, H, W, 3]
            has_normal = nonzero_vectors(normals)
        else:
            normals = ctx.render.normals
            has_normal = mask
        rays = camera_rays(ctx.cameras.Ks, depth.shape[2], depth.shape[1], depth.dtype)  # [C, H, W, 3]
        if self.fused:
            return depth_normal_fused(depth, rays, normals, mask, has_normal)
        points = depth * rays  # [C, H, W, 3]
        dx, dy = forward_differences(points)  # [C, H, W-1, 3], [C, H-1, W, 3]
        mask_x, mask_y = pair_masks(mask)
        off_x = (dx * normals[:, :, :-1]).sum(dim=-1).abs()
        off_y = (dy * normals[:, :-1]).sum(dim=-1).abs()
        return (masked_mean(off_x, mask_x & has_normal[:, :, :-1])
                + masked_mean(off_y, mask_y & has_normal[:, :-1]))


def camera_rays(Ks: Tensor, width: int, height: int, dtype: torch.dtype) -> Tensor:
    """Rays [C, H, W, 3] at z = 1 through the pixel centres (col + 0.5, row + 0.5) of intrinsics Ks [C, 3, 3]."""
    cols = torch.arange(width, device=Ks.device, dtype=dtype) + 0.5
    rows = torch.arange(height, device=Ks.device, dtype=dtype) + 0.5
    v, u = torch.meshgrid(rows, cols, indexing="ij")
    pixels = torch.stack([u, v, torch.ones_like(u)], dim=-1)  # [H, W, 3] homogeneous, pixels
    return torch.einsum("cij,hwj->chwi", torch.linalg.inv(Ks.to(dtype)), pixels)
