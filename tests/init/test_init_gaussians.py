"""Plane-guided Gaussians: the normal axis is the shortest and is the plane normal."""

from __future__ import annotations

import numpy as np
import torch
from kornia.geometry.conversions import quaternion_to_rotation_matrix

from lhgs.init.base import PointCloud
from lhgs.init.gaussians import SH_C0, GaussianInitConfig, init_gaussians


def _cloud(n_planar: int = 400, n_free: int = 100) -> PointCloud:
    rng = np.random.default_rng(0)
    normal = np.array([1.0, 2.0, 2.0]) / 3.0
    t1 = np.cross(normal, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    uv = rng.uniform(-1, 1, (n_planar, 2))
    planar = uv[:, :1] * t1 + uv[:, 1:] * t2
    free = rng.uniform(-1, 1, (n_free, 3)) + 3.0
    means = np.concatenate([planar, free]).astype(np.float32)
    normals = np.concatenate([np.tile(normal, (n_planar, 1)), np.full((n_free, 3), np.nan)]).astype(np.float32)
    colors = rng.uniform(0, 1, (len(means), 3)).astype(np.float32)
    return PointCloud(means, colors, normals)


def test_normal_axis_is_shortest_and_matches_the_normal():
    cloud = _cloud()
    g = init_gaussians(cloud)
    R = quaternion_to_rotation_matrix(g.quats)  # (w, x, y, z)
    planar = torch.isfinite(torch.as_tensor(cloud.normals)).all(1)
    shortest = g.scales.argmin(1)
    assert (shortest[planar] == 2).all()
    axis = R[planar, :, 2]
    assert torch.allclose(axis.abs() @ torch.tensor([1.0, 2.0, 2.0]) / 3.0, torch.ones(int(planar.sum())), atol=1e-5)
    assert torch.allclose(g.scales[planar, 2], torch.full((int(planar.sum()),), 1e-3))
    # in-plane scales: the RMS of the 3-NN distances, isotropic in the plane
    assert torch.allclose(g.scales[planar, 0], g.scales[planar, 1])


def test_free_points_are_isotropic_and_defaults_hold():
    cloud = _cloud()
    g = init_gaussians(cloud, GaussianInitConfig(sh_degree=2))
    free = ~torch.isfinite(torch.as_tensor(cloud.normals)).all(1)
    s = g.scales[free]
    assert torch.allclose(s, s[:, :1].expand_as(s))
    assert torch.allclose(g.opacities, torch.full_like(g.opacities, 0.1))
    assert g.sh0.shape == (len(cloud), 1, 3) and g.shN.shape == (len(cloud), 8, 3)
    assert torch.allclose(g.sh0[:, 0] * SH_C0 + 0.5, torch.as_tensor(cloud.colors), atol=1e-6)


def test_normal_scale_stays_below_dense_in_plane_scales():
    cloud = _cloud()
    dense = PointCloud(cloud.means * 1e-3, cloud.colors, cloud.normals)  # neighbours ~0.1 mm apart
    g = init_gaussians(dense)
    planar = torch.isfinite(torch.as_tensor(dense.normals)).all(1)
    assert (g.scales[planar].argmin(1) == 2).all()
