"""Per-Gaussian normals for normal rendering (GaussianPro; LighthouseGS renders them too).

A Gaussian's normal is the axis of its smallest scale, flipped to face the camera and
rotated into the camera frame (OpenCV axes: x right, y down, z forward), so that the
rasterised normal map is directly comparable with camera-frame normal priors.
"""

from __future__ import annotations

import torch
from torch import Tensor


def camera_centres(viewmats: Tensor) -> Tensor:
    """World positions [C, 3] (metres) of the cameras of world-to-camera matrices [C, 4, 4]."""
    R, t = viewmats[:, :3, :3], viewmats[:, :3, 3]
    return -torch.einsum("cji,cj->ci", R, t)


def camera_normals(
    rotmats: Tensor,  # [N, 3, 3] Gaussian rotations (world)
    scales: Tensor,  # [N, 3] metres
    means: Tensor,  # [N, 3] world, metres
    viewmats: Tensor,  # [C, 4, 4] world-to-camera
) -> Tensor:
    """Unit normals [C, N, 3] in each camera's frame, facing that camera."""
    axis = smallest_axis(rotmats, scales)  # [N, 3]
    to_camera = camera_centres(viewmats)[:, None, :] - means[None, :, :]  # [C, N, 3]
    facing = (to_camera * axis[None]).sum(dim=-1, keepdim=True)
    world = torch.where(facing < 0, -axis[None], axis[None])  # [C, N, 3]
    return torch.einsum("cij,cnj->cni", viewmats[:, :3, :3], world)


def smallest_axis(rotmats: Tensor, scales: Tensor) -> Tensor:
    """[N, 3] the world axis (rotation column) of each Gaussian's smallest scale; ties pick the
    first axis, as argmin does everywhere."""
    shortest = scales.argmin(dim=-1)
    return rotmats.gather(2, shortest[:, None, None].expand(-1, 3, 1))[..., 0]
