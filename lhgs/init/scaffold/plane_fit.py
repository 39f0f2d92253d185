"""Least-squares 3D planes through segment points, and lifting pixels onto them by ray-plane intersection."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lhgs.init.huber import huber_weights


@dataclass(frozen=True)
class Plane:
    """Plane n . x = offset in camera coordinates (metres); ``normal`` is unit and faces the camera."""

    normal: np.ndarray  # [3]
    offset: float  # metres; negative, since the camera (the origin) is on the side the normal faces
    rms_m: float  # RMS point-to-plane distance of the points it was fitted to


def fit_plane(points: np.ndarray, weights: np.ndarray | None = None) -> Plane:
    """(Weighted) total-least-squares plane through points [N, 3] (N >= 3), metres; weights [N] >= 0.
    The normal faces the origin (the camera, in camera coordinates)."""
    if weights is None:  # unit weights, skipped: multiplying by 1 and sqrt(1) are exact
        total = float(len(points))
        centroid = column_sums(points) / total
        centred = points - centroid
    else:
        total = weights.sum()
        centroid = column_sums(weights[:, None] * points) / total
        centred = np.sqrt(weights)[:, None] * (points - centroid)
    # The 3 x 3 scatter matrix's eigenvectors are the SVD's right singular vectors; squaring the
    # spread costs nothing here (planes of centimetre noise over metres, in float64). The RMS is
    # taken from the distances, not the eigenvalue, whose rounding would show as 1e-8 m on a plane.
    normal = np.linalg.eigh(centred.T @ centred)[1][:, 0]
    if normal @ centroid > 0:  # face the camera at the origin
        normal = -normal
    distance = centred @ normal
    rms = float(np.sqrt(distance @ distance / total))
    return Plane(normal, float(normal @ centroid), rms)


def column_sums(a: np.ndarray) -> np.ndarray:
    """[F] ``a.sum(0)`` of rows a [N, F] (float64): numpy adds the rows in order along axis 0,
    so a compiled loop gives its bits, four times faster at a plane's 5,000 points."""
    out = np.zeros(a.shape[1])
    _column_sums_kernel(np.ascontiguousarray(a, np.float64), out)
    return out


@numba.njit(cache=True)
def _column_sums_kernel(a, out):
    """Writes ``out`` [F] = the in-order sums of the columns of a [N, F] (zeros for N = 0)."""
    if a.shape[0] == 0:
        return
    out[:] = a[0]
    for i in range(1, a.shape[0]):
        for j in range(a.shape[1]):
            out[j] += a[i, j]


def fit_plane_huber(points: np.ndarray, weights: np.ndarray, huber_m: float, iterations: int) -> Plane:
    """Plane through points [N, 3] (metres) with base weights [N], robust to outliers by Huber
    IRLS on the point-to-plane distance (threshold ``huber_m``, metres)."""
    plane = fit_plane(points, weights)
    for _ in range(iterations):
        distance = np.abs(points @ plane.normal - plane.offset)
        plane = fit_plane(points, weights * huber_weights(distance, huber_m))
    return plane


def lift_onto_plane(rays: np.ndarray, plane: Plane, min_cos: float) -> np.ndarray:
    """Z-depth [N] (metres) where camera rays [N, 3] (z = 1) meet ``plane``; NaN where the ray
    meets it at a grazing angle, |n . d| <= min_cos for the unit ray direction d, or behind the camera.

    Near-parallel rays amplify any error of the plane into huge depths, hence the skip.
    """
    depth = np.empty(len(rays))
    _lift_kernel(np.ascontiguousarray(rays, np.float64), rays @ plane.normal, float(plane.offset), float(min_cos),
                 depth)
    return depth


# Compiled after numpy's matrix-vector product (its rounding is the reference): the ray norms,
# cosines, division and selection as numpy computed them, without their six [N] temporaries.
@numba.njit(cache=True, error_model="numpy")  # x / 0 gives inf or NaN, as in numpy
def _lift_kernel(rays, n_dot_r, offset, min_cos, depth):
    """Writes ``depth`` [N] for rays [N, 3] with n . r = ``n_dot_r`` [N] on the plane n . x = offset."""
    for i in range(rays.shape[0]):
        cos = np.abs(n_dot_r[i]) / np.sqrt(rays[i, 0] * rays[i, 0] + rays[i, 1] * rays[i, 1] + rays[i, 2] * rays[i, 2])
        z = offset / n_dot_r[i]
        depth[i] = z if cos > min_cos and z > 0 else np.nan
