"""Real spherical harmonics up to degree 3, in the 3DGS / gsplat coefficient layout.

Coefficient k of a Gaussian's [K, 3] table multiplies basis Y_k(d) for the unit view
direction d (camera centre to Gaussian, world frame). Constants are the orthonormal real
SH normalisations; the signs follow 3DGS (Kerbl et al. 2023), so trained checkpoints
from gsplat load unchanged.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

_C0 = 0.28209479177387814  # 1 / (2 sqrt(pi))
_C1 = 0.4886025119029199  # sqrt(3 / (4 pi))
_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def sh_bases(degree: int, dirs: Tensor) -> Tensor:
    """Basis values [..., (degree + 1)^2] at unit directions [..., 3]."""
    if not 0 <= degree <= 3:
        raise ValueError(f"sh_degree = {degree}: supported degrees are 0 to 3")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, _C0)]
    if degree >= 1:
        out += [-_C1 * y, _C1 * z, -_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            _C2[0] * x * y,
            _C2[1] * y * z,
            _C2[2] * (2.0 * zz - xx - yy),
            _C2[3] * x * z,
            _C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            _C3[0] * y * (3.0 * xx - yy),
            _C3[1] * x * y * z,
            _C3[2] * y * (4.0 * zz - xx - yy),
            _C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            _C3[4] * x * (4.0 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


def sh_to_rgb(
    degree: int,
    coeffs: Tensor,  # [C, N, K, 3] with K >= (degree + 1)^2
    means: Tensor,  # [N, 3] world, metres
    cam_centres: Tensor,  # [C, 3] world, metres
) -> Tensor:
    """View-dependent colours [C, N, 3]: clamp_min(SH(d) + 0.5, 0) as gsplat does."""
    n_bases = (degree + 1) ** 2
    if coeffs.shape[-2] < n_bases:
        raise ValueError(f"colors: {coeffs.shape[-2]} SH coefficients per Gaussian, "
                         f"sh_degree = {degree} needs {n_bases}")
    dirs = F.normalize(means[None, :, :] - cam_centres[:, None, :], dim=-1)  # [C, N, 3]
    bases = sh_bases(degree, dirs)  # [C, N, n_bases]
    rgb = (bases[..., None] * coeffs[..., :n_bases, :]).sum(dim=-2)
    return torch.clamp_min(rgb + 0.5, 0.0)
