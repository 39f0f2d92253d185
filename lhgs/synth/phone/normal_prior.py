"""The synthetic monocular normal prior: true normals, blurred, then each rotated by a
smooth random angle.

The rotation of a pixel is a tangent vector whose two components are Gaussian fields of
equal std s, smooth over ``noise_corr_sigma_frac``; its length, the angular error, is then
Rayleigh-distributed with mean s * sqrt(pi / 2) = ``noise_deg``. Normals stay unit length
and are turned back towards the camera where noise tipped them away.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter

from lhgs.data.capture import Intrinsics
from lhgs.synth.config import NormalPriorConfig


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _smooth_unit_noise(shape: tuple[int, int], sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """[H, W, 2] Gaussian noise smoothed over sigma_px, rescaled to unit std per component."""
    noise = rng.standard_normal((*shape, 2))
    # Wrap-around smoothing keeps the noise statistics the same at the border as inside.
    if sigma_px > 0:
        noise = np.stack([gaussian_filter(noise[..., k], sigma_px, mode="wrap") for k in range(2)], axis=-1)
    return noise / noise.reshape(-1, 2).std(axis=0)


def view_rays_gl(intrinsics: Intrinsics) -> np.ndarray:
    """[H, W, 3] unit camera-frame (OpenGL) directions through the pixel centres."""
    u, v = np.meshgrid(np.arange(intrinsics.width) + 0.5, np.arange(intrinsics.height) + 0.5)
    rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, -(v - intrinsics.cy) / intrinsics.fy, -np.ones_like(u)],
                    axis=-1)
    return _unit(rays)


def make_normal_prior(normal_gl: np.ndarray, intrinsics: Intrinsics, cfg: NormalPriorConfig,
                      rng: np.random.Generator) -> np.ndarray:
    """True camera-frame normals [H, W, 3] (OpenGL, facing the camera) -> prior [H, W, 3] float32."""
    H, W = normal_gl.shape[:2]
    n = normal_gl.astype(np.float64)
    blur_px = cfg.blur_sigma_frac * W
    if blur_px > 0:
        n = _unit(np.stack([gaussian_filter(n[..., k], blur_px, mode="nearest") for k in range(3)], axis=-1))
    # Any unit vector not parallel to n spans the tangent plane with it.
    helper = np.where(np.abs(n[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    t1 = _unit(np.cross(n, helper))
    t2 = np.cross(n, t1)
    std_rad = math.radians(cfg.noise_deg) / math.sqrt(math.pi / 2.0)
    g = std_rad * _smooth_unit_noise((H, W), cfg.noise_corr_sigma_frac * W, rng)
    tangent = g[..., :1] * t1 + g[..., 1:] * t2
    angle = np.linalg.norm(tangent, axis=-1, keepdims=True)
    direction = tangent / np.maximum(angle, 1e-12)
    noisy = np.cos(angle) * n + np.sin(angle) * direction
    # Mirror normals that face away from the camera back through the plane facing it.
    rays = view_rays_gl(intrinsics)
    away = np.maximum(np.sum(noisy * rays, axis=-1, keepdims=True), 0.0)
    return _unit(noisy - 2.0 * away * rays).astype(np.float32)
