"""Least-squares 3D planes through segment points, and lifting pixels onto them by ray-plane intersection."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """Plane n . x = offset in camera coordinates (metres); ``normal`` is unit and faces the camera."""

    normal: np.ndarray  # [3]
    offset: float  # metres; negative, since the camera (the origin) is on the side the normal faces
    rms_m: float  # RMS point-to-plane distance of the points it was fitted to


def fit_plane(points: np.ndarray, weights: np.ndarray | None = None) -> Plane:
    """(Weighted) total-least-squares plane through points [N, 3] (N >= 3), metres; weights [N] >= 0.
    The normal faces the origin (the camera, in camera coordinates)."""
    w = np.ones(len(points)) if weights is None else weights
    centroid = (w[:, None] * points).sum(0) / w.sum()
    _, sing, vt = np.linalg.svd(np.sqrt(w)[:, None] * (points - centroid), full_matrices=False)
    normal = vt[-1]
    if normal @ centroid > 0:  # face the camera at the origin
        normal = -normal
    rms = float(sing[-1] / np.sqrt(w.sum())) if len(sing) == 3 else 0.0
    return Plane(normal, float(normal @ centroid), rms)


def fit_plane_huber(points: np.ndarray, weights: np.ndarray, huber_m: float, iterations: int) -> Plane:
    """Plane through points [N, 3] (metres) with base weights [N], robust to outliers by Huber
    IRLS on the point-to-plane distance (threshold ``huber_m``, metres)."""
    plane = fit_plane(points, weights)
    for _ in range(iterations):
        distance = np.abs(points @ plane.normal - plane.offset)
        plane = fit_plane(points, weights * np.minimum(1.0, huber_m / np.maximum(distance, 1e-12)))
    return plane


def lift_onto_plane(rays: np.ndarray, plane: Plane, min_cos: float) -> np.ndarray:
    """Z-depth [N] (metres) where camera rays [N, 3] (z = 1) meet ``plane``; NaN where the ray
    meets it at a grazing angle, |n . d| <= min_cos for the unit ray direction d, or behind the camera.

    Near-parallel rays amplify any error of the plane into huge depths, hence the skip.
    """
    n_dot_r = rays @ plane.normal
    cos = np.abs(n_dot_r) / np.linalg.norm(rays, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = plane.offset / n_dot_r
    return np.where((cos > min_cos) & (depth > 0), depth, np.nan)
