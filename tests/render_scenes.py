"""Small 3D Gaussian scenes and cameras for the renderer's tests."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


def pinhole_Ks(C: int, width: int, height: int, focal_px: float, dtype=torch.float32) -> Tensor:
    """[C, 3, 3] intrinsics with the principal point at the image centre."""
    K = torch.tensor([[focal_px, 0.0, width / 2], [0.0, focal_px, height / 2], [0.0, 0.0, 1.0]], dtype=dtype)
    return K.repeat(C, 1, 1)


def viewmat(yaw_rad: float = 0.0, translation=(0.0, 0.0, 0.0), dtype=torch.float32) -> Tensor:
    """[4, 4] world-to-camera: a rotation by ``yaw_rad`` about y, then ``translation`` (metres)."""
    c, s = torch.cos(torch.tensor(yaw_rad)), torch.sin(torch.tensor(yaw_rad))
    T = torch.eye(4, dtype=dtype)
    T[:3, :3] = torch.tensor([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=dtype)
    T[:3, 3] = torch.tensor(translation, dtype=dtype)
    return T


@dataclass
class Scene:
    means: Tensor  # [N, 3]
    quats: Tensor  # [N, 4]
    scales: Tensor  # [N, 3]
    opacities: Tensor  # [N]
    colors: Tensor  # [N, 3]

    def leaves(self) -> list[Tensor]:
        return [t.detach().clone().requires_grad_(True)
                for t in (self.means, self.quats, self.scales, self.opacities, self.colors)]


def random_scene(N: int, depth_m: tuple[float, float] = (2.0, 5.0), spread_m: float = 1.5,
                 scale_m: tuple[float, float] = (0.02, 0.3), seed: int = 0, dtype=torch.float32) -> Scene:
    """Gaussians in front of an identity camera (z in ``depth_m``), random shapes and colours."""
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(N, 3, generator=g) * 2 - 1) * spread_m
    means[:, 2] = depth_m[0] + (depth_m[1] - depth_m[0]) * torch.rand(N, generator=g)
    scales = scale_m[0] + (scale_m[1] - scale_m[0]) * torch.rand(N, 3, generator=g)
    return Scene(
        means=means.to(dtype), quats=torch.randn(N, 4, generator=g).to(dtype), scales=scales.to(dtype),
        opacities=(0.1 + 0.85 * torch.rand(N, generator=g)).to(dtype), colors=torch.rand(N, 3, generator=g).to(dtype),
    )
