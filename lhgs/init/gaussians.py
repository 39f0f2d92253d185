"""Plane-guided Gaussian initialization (LighthouseGS §3.2, docs/paper.md §1 step 6): Gaussians at
the scaffold points, sized from their nearest neighbours as in 3DGS, and flattened along the
plane normal where a point lies on a plane."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from kornia.geometry.conversions import rotation_matrix_to_quaternion
from scipy.spatial import cKDTree

from lhgs.init.base import PointCloud

# The zeroth spherical-harmonic basis constant, 1 / (2 sqrt(pi)).
SH_C0 = 0.28209479177387814


@dataclass(frozen=True)
class GaussianInitConfig:
    # Spherical-harmonic degree of the colour model; gsplat and 3DGS use 3.
    sh_degree: int = 3
    # Flatten Gaussians on planes (LighthouseGS's plane-guided init); False gives 3DGS's
    # isotropic Gaussians even where the init has normals.
    plane_guided: bool = True
    # Initial opacity, 3DGS/gsplat's default (the paper states none).
    opacity: float = 0.1
    # Neighbours for the initial scale: RMS distance to the 3 nearest, as gsplat's trainer.
    neighbours: int = 3
    # Scale along the plane normal (metres), the paper's "minimal value"; GeoGaussian's 1e-3.
    normal_scale_m: float = 1e-3
    # The normal scale is also capped at this share of the in-plane scale, so that the normal
    # axis stays strictly the shortest even where points are denser than 1 mm.
    max_normal_ratio: float = 0.5
    # Floor on the neighbour distance (metres): duplicate points would otherwise give a zero
    # scale, whose log is -inf once a trainer optimises log-scales.
    min_scale_m: float = 1e-6
    # In-plane scales of a planar Gaussian as a multiple of the neighbour scale: 1 (LighthouseGS,
    # 3DGS's size); GeoGaussian's sqrt(d^2 / 2) is 1/sqrt(2).
    in_plane_scale: float = 1.0
    # Largest neighbour scale (metres) of a planar Gaussian before in_plane_scale; None: none.
    # GeoGaussian clamps d^2 to 0.01, i.e. 0.1 in its (COLMAP) units.
    max_plane_scale_m: float | None = None
    # The DC colour: "rgb" from the point colours (3DGS, gsplat), "zero" (GeoGaussian: SH DC 0,
    # a mid grey once rendered).
    sh_dc: str = "rgb"

    def validate(self) -> None:
        if self.sh_degree < 0 or self.neighbours < 1:
            raise ValueError("sh_degree must be >= 0 and neighbours >= 1")
        if not 0.0 < self.opacity < 1.0:
            raise ValueError(f"opacity = {self.opacity}: must lie in (0, 1)")
        if self.normal_scale_m <= 0 or self.min_scale_m <= 0 or not 0 < self.max_normal_ratio < 1:
            raise ValueError("normal_scale_m and min_scale_m must be positive, max_normal_ratio in (0, 1)")
        if self.in_plane_scale <= 0 or (self.max_plane_scale_m is not None and self.max_plane_scale_m <= 0):
            raise ValueError("in_plane_scale and max_plane_scale_m must be positive")
        if self.sh_dc not in ("rgb", "zero"):
            raise ValueError(f"sh_dc = {self.sh_dc!r}: must be 'rgb' or 'zero'")


@dataclass
class GaussianParams:
    """Activated Gaussian parameters under gsplat's names (float32 torch tensors)."""

    means: torch.Tensor  # [N, 3] world, metres
    quats: torch.Tensor  # [N, 4] unit quaternions (w, x, y, z), local-to-world rotation
    scales: torch.Tensor  # [N, 3] standard deviations along the rotation's columns, metres
    opacities: torch.Tensor  # [N] in (0, 1)
    sh0: torch.Tensor  # [N, 1, 3] DC spherical-harmonic coefficients
    shN: torch.Tensor  # [N, (sh_degree + 1)^2 - 1, 3] higher bands, zero
    planar: torch.Tensor | None = None  # [N] bool: initialized flat on a plane (rotation's third axis the normal)


def rgb_to_sh(rgb: np.ndarray) -> np.ndarray:
    """DC coefficient [..., 3] whose rendered colour is ``rgb`` [..., 3] (in [0, 1])."""
    return (rgb - 0.5) / SH_C0


def neighbour_scales(means: np.ndarray, k: int, min_scale_m: float) -> np.ndarray:
    """[N] RMS distance (metres) of each point [N, 3] to its k nearest other points."""
    if len(means) < 2:
        return np.full(len(means), min_scale_m)
    k = min(k, len(means) - 1)
    dist, _ = cKDTree(means).query(means, k=k + 1)  # the first neighbour is the point itself
    return np.maximum(np.sqrt((dist[:, 1:] ** 2).mean(1)), min_scale_m)


def plane_bases(normals: np.ndarray) -> np.ndarray:
    """Right-handed rotations [N, 3, 3] whose third column is each unit normal [N, 3]."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(normals, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    return np.stack([t1, t2, normals], axis=2)


def init_gaussians(points: PointCloud, cfg: GaussianInitConfig = GaussianInitConfig()) -> GaussianParams:
    """Gaussians at ``points``: isotropic at the neighbour scale, except that a point with a plane
    normal gets a rotation whose third axis is the normal and a minimal scale along it."""
    n = len(points)
    means = np.asarray(points.means, dtype=np.float64)
    scale = neighbour_scales(means, cfg.neighbours, cfg.min_scale_m)
    scales = np.repeat(scale[:, None], 3, axis=1)
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))  # identity (3DGS); gsplat draws random ones
    normals = points.normals if points.normals is not None else np.full((n, 3), np.nan)
    planar = np.isfinite(normals).all(1) & cfg.plane_guided
    if planar.any():
        unit = normals[planar] / np.linalg.norm(normals[planar], axis=1, keepdims=True)
        bases = torch.as_tensor(plane_bases(unit.astype(np.float64)))
        quats[planar] = rotation_matrix_to_quaternion(bases).numpy()  # (w, x, y, z)
        in_plane = scale[planar] if cfg.max_plane_scale_m is None else np.minimum(scale[planar], cfg.max_plane_scale_m)
        scales[planar, :2] = cfg.in_plane_scale * in_plane[:, None]
        scales[planar, 2] = np.minimum(cfg.normal_scale_m, cfg.max_normal_ratio * scales[planar, 0])
    num_rest = (cfg.sh_degree + 1) ** 2 - 1

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32)

    return GaussianParams(
        means=tensor(means),
        quats=tensor(quats),
        scales=tensor(scales),
        opacities=torch.full((n,), cfg.opacity, dtype=torch.float32),
        sh0=tensor(rgb_to_sh(np.asarray(points.colors, dtype=np.float64))[:, None, :]) if cfg.sh_dc == "rgb"
        else torch.zeros((n, 1, 3), dtype=torch.float32),
        shN=torch.zeros((n, num_rest, 3), dtype=torch.float32),
        planar=torch.as_tensor(planar),
    )
