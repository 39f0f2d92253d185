"""Benchmark scenes: a box room of thin wall-aligned splats seen from inside, and uniform noise.

The room imitates what a trained indoor scene looks like to the rasterizer: most Gaussians
are flat discs lying on the walls, floor and ceiling (normal scale 1 mm), with sizes
spread over an order of magnitude (fine texture next to large flat patches) and mostly
high opacities. "uniform" fills the room volume with isotropic blobs of random opacity:
no surface structure, many overlapping semi-transparent layers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

# Room extent (metres) around the camera at the origin: 4 m x 2.6 m x 5 m (x, y, z).
ROOM_HALF_M = (2.0, 1.3, 2.5)
# Horizontal field of view of the benchmark camera, radians (a phone's main camera).
FOV_X_RAD = math.radians(70.0)


@dataclass(frozen=True)
class Workload:
    distribution: str  # "room" or "uniform"
    n_gaussians: int
    width: int
    height: int

    @property
    def label(self) -> str:
        return f"{self.distribution}-{self.n_gaussians // 1000}k-{self.width}x{self.height}"


@dataclass
class Scene3D:
    means: Tensor  # [N, 3] metres
    quats: Tensor  # [N, 4] (w, x, y, z)
    scales: Tensor  # [N, 3] metres
    opacities: Tensor  # [N]
    colors: Tensor  # [N, 3]
    viewmats: Tensor  # [1, 4, 4] world-to-camera, OpenCV axes
    Ks: Tensor  # [1, 3, 3] pixels

    def leaves(self) -> list[Tensor]:
        """Fresh requires-grad copies of (means, quats, scales, opacities, colors)."""
        return [t.detach().clone().requires_grad_(True) for t in (self.means, self.quats, self.scales,
                                                                  self.opacities, self.colors)]


def camera(width: int, height: int) -> tuple[Tensor, Tensor]:
    """Viewmat [1, 4, 4] at the room centre, turned 30 degrees and tilted down 10, and Ks [1, 3, 3]."""
    yaw, pitch = math.radians(30.0), math.radians(-10.0)
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    R_yaw = torch.tensor([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    R_pitch = torch.tensor([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    viewmat = torch.eye(4)
    viewmat[:3, :3] = R_pitch @ R_yaw
    focal = 0.5 * width / math.tan(0.5 * FOV_X_RAD)
    K = torch.tensor([[focal, 0.0, width / 2], [0.0, focal, height / 2], [0.0, 0.0, 1.0]])
    return viewmat[None], K[None]


def rotmat_to_quat(R: Tensor) -> Tensor:
    """[N, 3, 3] proper rotations -> [N, 4] unit quaternions (w, x, y, z), via the largest component."""
    m = R
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    candidates = torch.stack([
        torch.stack([1 + trace, m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1),
        torch.stack([m[:, 2, 1] - m[:, 1, 2], 1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], m[:, 0, 1] + m[:, 1, 0],
                     m[:, 0, 2] + m[:, 2, 0]], -1),
        torch.stack([m[:, 0, 2] - m[:, 2, 0], m[:, 0, 1] + m[:, 1, 0], 1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2],
                     m[:, 1, 2] + m[:, 2, 1]], -1),
        torch.stack([m[:, 1, 0] - m[:, 0, 1], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1],
                     1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2]], -1),
    ], 1)  # [N, 4 candidates, 4]
    best = torch.stack([trace, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], -1).argmax(-1)
    q = candidates[torch.arange(R.shape[0]), best]
    return torch.nn.functional.normalize(q, dim=-1)


def box_room(n: int, g: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Means, quats, scales, opacities of ``n`` discs on the six faces of the room (area-weighted)."""
    half = torch.tensor(ROOM_HALF_M)
    faces = []  # (normal axis, sign)
    areas = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for sign in (-1.0, 1.0):
            faces.append((axis, sign))
            areas.append(4 * half[others[0]] * half[others[1]])
    face = torch.multinomial(torch.tensor(areas), n, replacement=True, generator=g)
    means = (torch.rand(n, 3, generator=g) * 2 - 1) * half
    normals = torch.zeros(n, 3)
    for i, (axis, sign) in enumerate(faces):
        on = face == i
        means[on, axis] = sign * half[axis]
        normals[on, axis] = -sign  # facing into the room
    # In-plane frame: a random tangent, the bitangent, then the normal as the third axis.
    helper = torch.where(normals[:, 1:2].abs() > 0.5, torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[0.0, 1.0, 0.0]]))
    t1 = torch.nn.functional.normalize(torch.cross(helper, normals, dim=-1), dim=-1)
    t2 = torch.cross(normals, t1, dim=-1)
    angle = torch.rand(n, 1, generator=g) * 2 * math.pi
    u = torch.cos(angle) * t1 + torch.sin(angle) * t2
    v = torch.cross(normals, u, dim=-1)
    quats = rotmat_to_quat(torch.stack([u, v, normals], dim=-1))
    # Mixed sizes: in-plane scales log-uniform in [1 cm, 15 cm], anisotropy up to 3:1.
    size = torch.exp(math.log(0.01) + (math.log(0.15) - math.log(0.01)) * torch.rand(n, 1, generator=g))
    aspect = 1 + 2 * torch.rand(n, 1, generator=g)
    scales = torch.cat([size, size / aspect, torch.full((n, 1), 1e-3)], dim=-1)
    # Trained scenes: most surface splats nearly opaque, a tail of faint ones.
    opacities = torch.where(torch.rand(n, generator=g) < 0.7, 0.7 + 0.29 * torch.rand(n, generator=g),
                            0.02 + 0.5 * torch.rand(n, generator=g))
    return means, quats, scales, opacities


def uniform_cloud(n: int, g: torch.Generator) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Means uniform in the room volume, random orientations, scales 1-10 cm, opacities uniform."""
    half = torch.tensor(ROOM_HALF_M)
    means = (torch.rand(n, 3, generator=g) * 2 - 1) * half
    quats = torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=-1)
    scales = 0.01 + 0.09 * torch.rand(n, 3, generator=g)
    opacities = 0.05 + 0.9 * torch.rand(n, generator=g)
    return means, quats, scales, opacities


def make_scene(work: Workload, seed: int = 0) -> Scene3D:
    g = torch.Generator().manual_seed(seed)
    build = box_room if work.distribution == "room" else uniform_cloud
    means, quats, scales, opacities = build(work.n_gaussians, g)
    colors = torch.rand(work.n_gaussians, 3, generator=g)
    viewmats, Ks = camera(work.width, work.height)
    return Scene3D(means, quats, scales, opacities, colors, viewmats, Ks)
