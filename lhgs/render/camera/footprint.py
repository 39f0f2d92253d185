"""Screen-space footprint of projected Gaussians, shared by every camera model.

Given image-plane means and 2D covariances, this applies gsplat 1.5.3's fused-projection
tail: eps2d dilation, the conic (inverse covariance), the opacity-aware per-axis radius
and culling. Culled Gaussians get radii 0 and zero means2d / conics / depths, as gsplat's
kernel leaves them; all arithmetic on them is kept finite so masked gradients stay 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lhgs.render.raster_torch import ALPHA_MIN

# gsplat's 3-sigma-ish cut-off (its kernels use 3.33 standard deviations).
MAX_EXTEND = 3.33
# Radii are stored as int32; this cap (still larger than any image) keeps ceil() of a
# huge footprint from overflowing the cast. It changes no tile assignment.
MAX_RADIUS_PX = float(2**24)


@dataclass
class Projected:
    """Per-camera, per-Gaussian projection results ([C, N, ...])."""

    means2d: Tensor  # [C, N, 2] pixels
    conics: Tensor  # [C, N, 3] inverse 2D covariance (a, b, c), 1/pixels^2
    depths: Tensor  # [C, N] metres: camera z (pinhole) or range (equirect)
    radii: Tensor  # [C, N, 2] int32 pixels, 0 = culled
    opacities: Tensor  # [C, N] opacities the raster uses (compensated when antialiased)


def finish_footprint(
    means2d: Tensor,  # [C, N, 2] pixels
    covars2d: Tensor,  # [C, N, 2, 2] pixels^2, before dilation
    depths: Tensor,  # [C, N] metres
    in_range: Tensor,  # [C, N] bool: passed the camera model's near/far test
    opacities: Tensor,  # [N] in [0, 1]
    width: int,
    height: int,
    eps2d: float,
    antialiased: bool,
    check_x_bounds: bool = True,
) -> Projected:
    """Dilate, invert and bound the 2D footprints; cull what cannot touch the image.

    ``antialiased`` multiplies opacities by sqrt(det(cov) / det(cov + eps2d I)) (Mip-Splatting
    compensation, gsplat's rasterize_mode="antialiased"); otherwise the dilation is "classic"
    and simply widens every splat. ``check_x_bounds=False`` skips the horizontal in-image
    test for cameras whose x wraps around (equirect).
    """
    a = covars2d[..., 0, 0]
    b = 0.5 * (covars2d[..., 0, 1] + covars2d[..., 1, 0])
    c = covars2d[..., 1, 1]
    det_orig = a * c - b * b
    a, c = a + eps2d, c + eps2d
    det = a * c - b * b
    valid = in_range & (det > 0)
    det_safe = torch.where(valid, det, torch.ones_like(det))
    conics = torch.stack([c / det_safe, -b / det_safe, a / det_safe], dim=-1)

    C = means2d.shape[0]
    opac = opacities[None, :].expand(C, -1)
    if antialiased:
        opac = opac * torch.sqrt(torch.clamp_min(det_orig / det_safe, 0.0))
    valid = valid & (opac >= ALPHA_MIN)
    radii = _radii(a, c, opac, valid)
    if check_x_bounds:
        valid &= (means2d[..., 0] + radii[..., 0] > 0) & (means2d[..., 0] - radii[..., 0] < width)
    valid &= (means2d[..., 1] + radii[..., 1] > 0) & (means2d[..., 1] - radii[..., 1] < height)
    valid &= (radii > 0).any(dim=-1)

    keep = valid[..., None]
    return Projected(
        means2d=torch.where(keep, means2d, torch.zeros_like(means2d)),
        conics=torch.where(keep, conics, torch.zeros_like(conics)),
        depths=torch.where(valid, depths, torch.zeros_like(depths)),
        radii=torch.where(keep, radii, torch.zeros_like(radii)).to(torch.int32),
        opacities=opac,
    )


@torch.no_grad()
def _radii(var_x: Tensor, var_y: Tensor, opacities: Tensor, valid: Tensor) -> Tensor:
    """Opacity-aware per-axis radius [C, N, 2] in pixels (float, whole numbers).

    Beyond extend = sqrt(2 ln(opacity / (1/255))) standard deviations the splat's alpha is
    below 1/255 and is skipped by the raster anyway (gsplat 1.5.x, arXiv 2402.00525 B.2).
    """
    ratio = torch.where(valid, opacities / ALPHA_MIN, torch.ones_like(opacities))
    extend = torch.clamp(torch.sqrt(2.0 * torch.log(ratio.clamp_min(1.0))), max=MAX_EXTEND)
    sd = torch.sqrt(torch.stack([var_x, var_y], dim=-1).clamp_min(0.0))
    radii = torch.ceil(extend[..., None] * sd).clamp(max=MAX_RADIUS_PX)
    return torch.where(valid[..., None], radii, torch.zeros_like(radii))
