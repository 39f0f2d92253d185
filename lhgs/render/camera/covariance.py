"""3D Gaussian shape: rotation from a quaternion, covariance from rotation and scales."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices [N, 3, 3] from quaternions [N, 4] (w, x, y, z); need not be unit."""
    w, x, y, z = F.normalize(quats, dim=-1).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(quats.shape[:-1] + (3, 3))


def covariance_3d(rotmats: Tensor, scales: Tensor) -> Tensor:
    """World covariances R diag(s^2) R^T [N, 3, 3] from rotations [N, 3, 3] and scales [N, 3] (metres)."""
    M = rotmats * scales[..., None, :]
    return M @ M.transpose(-1, -2)
