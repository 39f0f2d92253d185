"""EWA projection of 3D Gaussians through a pinhole camera (gsplat 1.5.3 numerics), in torch.

Differentiable with autograd with respect to means, quats, scales, opacities, viewmats and
Ks; shared by the "torch" and "cpu" raster backends. The Jacobian of the perspective map
is evaluated at the camera-frame mean with x/z and y/z clamped to the view frustum widened
by 30 % of tan(fov/2) on each side (gsplat's ``lim = (W - cx)/fx + 0.3 tan_fovx`` rule), so
Gaussians far outside the image do not get huge, sheared footprints.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.render.camera.footprint import Projected, finish_footprint

# Fraction of tan(fov/2) by which gsplat widens the frustum before clamping the Jacobian.
FRUSTUM_MARGIN = 0.3


def world_to_camera(
    means: Tensor,  # [N, 3] world, metres
    covars: Tensor,  # [N, 3, 3] world, metres^2
    viewmats: Tensor,  # [C, 4, 4] world-to-camera
) -> tuple[Tensor, Tensor]:
    """Camera-frame means [C, N, 3] and covariances [C, N, 3, 3]."""
    R, t = viewmats[:, :3, :3], viewmats[:, :3, 3]
    means_c = torch.einsum("cij,nj->cni", R, means) + t[:, None, :]
    covars_c = torch.einsum("cij,njk,clk->cnil", R, covars, R)
    return means_c, covars_c


def project_pinhole(
    means_c: Tensor,  # [C, N, 3] camera frame (OpenCV), metres
    covars_c: Tensor,  # [C, N, 3, 3] camera frame, metres^2
    opacities: Tensor,  # [N] in [0, 1]
    Ks: Tensor,  # [C, 3, 3] pixels
    width: int,
    height: int,
    near_plane: float,
    far_plane: float,
    eps2d: float,
    antialiased: bool,
) -> Projected:
    """Pinhole means2d, conics, z-depths and radii; Gaussians with z outside [near, far] are culled."""
    x, y, z = means_c.unbind(-1)
    in_range = (z >= near_plane) & (z <= far_plane)
    # Culled Gaussians still flow through the arithmetic: a stand-in depth keeps it finite.
    z = torch.where(in_range, z, torch.ones_like(z))
    fx, fy = Ks[:, 0, 0, None], Ks[:, 1, 1, None]  # [C, 1]
    cx, cy = Ks[:, 0, 2, None], Ks[:, 1, 2, None]

    margin_x = FRUSTUM_MARGIN * 0.5 * width / fx
    margin_y = FRUSTUM_MARGIN * 0.5 * height / fy
    u = torch.minimum(torch.maximum(x / z, -(cx / fx + margin_x)), (width - cx) / fx + margin_x)
    v = torch.minimum(torch.maximum(y / z, -(cy / fy + margin_y)), (height - cy) / fy + margin_y)
    zero = torch.zeros_like(z)
    J = torch.stack(
        [fx / z, zero, -fx * u / z, zero, fy / z, -fy * v / z], dim=-1
    ).reshape(z.shape + (2, 3))  # [C, N, 2, 3]
    covars2d = J @ covars_c @ J.transpose(-1, -2)
    means2d = torch.stack([fx * x / z + cx, fy * y / z + cy], dim=-1)
    return finish_footprint(
        means2d, covars2d, means_c[..., 2], in_range, opacities, width, height, eps2d, antialiased
    )
