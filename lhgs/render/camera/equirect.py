"""Equirectangular (2:1 panorama) camera: longitude/latitude projection of 3D Gaussians.

Camera frame is OpenCV (x right, y down, z forward). A point p = (x, y, z) at range
r = |p| and horizontal radius rho = sqrt(x^2 + z^2) maps to

    longitude = atan2(x, z)   in (-pi, pi],  u = W (longitude / (2 pi) + 1/2)
    latitude  = atan2(y, rho) in [-pi/2, pi/2] (positive downwards),  v = H (latitude / pi + 1/2)

so the optical axis +z lands at the image centre and u grows to the right like a pinhole
image. Each Gaussian's 3D covariance goes through the Jacobian of (u, v) at its mean, a
local linearisation of the sphere map (as ODGS, arXiv 2410.20686, does through the tangent
plane). ``Ks`` define nothing for this model and are ignored.

Singularities:
- Poles: longitude is undefined on the vertical axis and du/dx grows like 1/cos(latitude).
  Gaussians whose mean lies within ``POLE_CAP_DEG`` of a pole are culled; everywhere else
  1/cos(latitude) <= 1/sin(POLE_CAP_DEG) (57x at 1 degree), so the footprint stays finite.
- Seam (longitude +-pi, the left/right image edge): ``wrap_seam`` duplicates every
  Gaussian whose footprint crosses an edge, shifted by +-W, so it renders on both sides;
  the copies are views of the same tensors, so their gradients sum back.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from lhgs.render.camera.footprint import Projected, finish_footprint
from lhgs.render.validation import RenderInputError

# Half-angle of the cone around each pole where longitude is ill-defined (degrees).
POLE_CAP_DEG = 1.0
# Number of copies per Gaussian after seam wrapping: as is, shifted by +W, shifted by -W.
SEAM_COPIES = 3


def check_panorama_size(width: int, height: int) -> None:
    if width != 2 * height:
        raise RenderInputError("width",
                               f"{width} with height {height}: equirect panoramas must be 2:1 (width = 2 height)")


def project_equirect(
    means_c: Tensor,  # [C, N, 3] camera frame (OpenCV), metres
    covars_c: Tensor,  # [C, N, 3, 3] camera frame, metres^2
    opacities: Tensor,  # [N] in [0, 1]
    width: int,
    height: int,
    near_plane: float,
    far_plane: float,
    eps2d: float,
    antialiased: bool,
) -> Projected:
    """Panorama means2d, conics, ranges (metres, used as depth) and radii, before seam wrapping."""
    check_panorama_size(width, height)
    x, y, z = means_c.unbind(-1)
    rho2 = x * x + z * z
    r2 = rho2 + y * y
    min_cos = math.sin(math.radians(POLE_CAP_DEG))
    in_range = (r2 >= near_plane**2) & (r2 <= far_plane**2) & (rho2 > (min_cos**2) * r2)
    # Culled Gaussians still flow through the arithmetic: stand-ins keep it finite.
    rho2 = torch.where(in_range, rho2, torch.ones_like(rho2))
    r2 = torch.where(in_range, r2, torch.full_like(r2, 2.0))
    rho = torch.sqrt(rho2)

    fu, fv = width / (2.0 * math.pi), height / math.pi  # pixels per radian
    u = fu * torch.atan2(x, z) + 0.5 * width
    v = fv * torch.atan2(y, rho) + 0.5 * height
    zero = torch.zeros_like(x)
    J = torch.stack(
        [
            fu * z / rho2, zero, -fu * x / rho2,
            -fv * x * y / (rho * r2), fv * rho / r2, -fv * y * z / (rho * r2),
        ],
        dim=-1,
    ).reshape(x.shape + (2, 3))  # [C, N, 2, 3]
    covars2d = J @ covars_c @ J.transpose(-1, -2)
    ranges = torch.sqrt(torch.where(in_range, x * x + y * y + z * z, torch.ones_like(x)))
    return finish_footprint(
        torch.stack([u, v], dim=-1), covars2d, ranges, in_range, opacities,
        width, height, eps2d, antialiased, check_x_bounds=False,
    )


def wrap_seam(proj: Projected, width: int) -> Projected:
    """Append copies shifted by +W and -W ([C, 3N, ...]); a copy is live only where the
    footprint crosses the left (resp. right) image edge."""
    m, r = proj.means2d, proj.radii
    crosses_left = (m[..., 0] - r[..., 0] < 0)[..., None]
    crosses_right = (m[..., 0] + r[..., 0] > width)[..., None]
    shift = m.new_tensor([float(width), 0.0])
    zero_r = torch.zeros_like(r)
    return Projected(
        means2d=torch.cat([m, m + shift, m - shift], dim=1),
        conics=repeat_copies(proj.conics),
        depths=repeat_copies(proj.depths),
        radii=torch.cat([r, torch.where(crosses_left, r, zero_r), torch.where(crosses_right, r, zero_r)], dim=1),
        opacities=repeat_copies(proj.opacities),
    )


def repeat_copies(t: Tensor) -> Tensor:
    """Per-Gaussian tensor [C, N, ...] -> the seam-wrapped layout [C, 3N, ...]."""
    return torch.cat([t] * SEAM_COPIES, dim=1)


def fold_copies(t: Tensor) -> Tensor:
    """Seam-wrapped per-copy values [C, 3N, ...] summed back per Gaussian [C, N, ...]."""
    C, n3 = t.shape[:2]
    return t.reshape(C, SEAM_COPIES, n3 // SEAM_COPIES, *t.shape[2:]).sum(dim=1)
