"""Voxel downsampling of a point set to a target count (docs/paper.md §1 step 5)."""

from __future__ import annotations

import numba
import numpy as np

# The voxel size is bisected geometrically between these shares of the cloud's extent; 14
# steps pin it to 0.1 % (a factor of 1e5 ** 2 ** -14), below any use of an exact count.
_SMALLEST_VOXEL_SHARE = 1e-5
_BISECTION_STEPS = 14


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Integer voxel index [N] of points [N, 3] (metres) on a grid of side ``voxel_m`` from their minimum corner."""
    return _keys(points, _bounds(points)[0], voxel_m)


def voxel_representatives(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of one point per occupied voxel: the point nearest its voxel's centroid.

    Keeping a real point rather than the centroid keeps its colour, normal and plane
    exact, and keeps voxels that straddle a room corner from producing points off both walls.
    """
    keys = voxel_keys(points, voxel_m)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    counts = np.diff(np.r_[starts, len(keys)])
    centroids = np.add.reduceat(points[order], starts, axis=0) / counts[:, None]  # [V, 3] float64
    return _nearest_to_centroids(np.ascontiguousarray(points), order, np.r_[starts, len(keys)], centroids)


def downsample_to_count(points: np.ndarray, target: int) -> tuple[np.ndarray, float | None]:
    """Indices of at most ``target`` points [N, 3] and the voxel size (metres) that gave them,
    the smallest size that does (None: no downsampling needed)."""
    if len(points) <= target:
        return np.arange(len(points)), None
    origin, top = _bounds(points)  # [3] each; the grid corner of every step
    hi = float((top - origin).max()) + 1e-9  # the extent, as np.ptp computes it
    lo = hi * _SMALLEST_VOXEL_SHARE
    for _ in range(_BISECTION_STEPS):
        mid = float(np.sqrt(lo * hi))
        if _distinct_count(_keys(points, origin, mid)) > target:
            lo = mid
        else:
            hi = mid
    return np.sort(voxel_representatives(points, hi)), hi


def _bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis minimum [3] and maximum [3] of points [N, 3]: one strided pass per column is 10
    times faster than ``points.min(0)``'s row-by-row reduction, with the same values (both exact)."""
    return (np.array([col.min() for col in points.T], points.dtype),
            np.array([col.max() for col in points.T], points.dtype))


def _keys(points: np.ndarray, origin: np.ndarray, voxel_m: float) -> np.ndarray:
    """``voxel_keys`` from a given grid corner ``origin`` [3]. The voxel size is rounded to the
    points' dtype first, as numpy's ``(points - origin) / voxel_m`` does with a Python float."""
    return _keys_kernel(np.ascontiguousarray(points), origin.astype(points.dtype), points.dtype.type(voxel_m))


# Compiled: numpy's version made five [N, 3] temporaries per bisection step, 7 ms beside the
# 1 ms of the sort that counts the keys.
@numba.njit(cache=True)
def _keys_kernel(points, origin, voxel):
    """Voxel index [N] of points [N, 3] on a grid of side ``voxel`` with its corner at ``origin`` [3]
    (both of the points' dtype, so that the arithmetic is numpy's); x slowest, z fastest."""
    n = points.shape[0]
    cells = np.empty((n, 3), np.int64)
    dims = np.ones(3, np.int64)  # cells per axis: the largest cell index + 1
    for i in range(n):
        for j in range(3):
            cells[i, j] = int(np.floor((points[i, j] - origin[j]) / voxel))
            dims[j] = max(dims[j], cells[i, j] + 1)
    keys = np.empty(n, np.int64)
    for i in range(n):
        keys[i] = (cells[i, 0] * dims[1] + cells[i, 1]) * dims[2] + cells[i, 2]
    return keys


# Compiled: a scan per voxel instead of numpy's per-point repeat of the centroids and a lexsort
# of (voxel, distance) pairs (the representatives of 150k points: 26 -> 14 ms).
@numba.njit(cache=True)
def _nearest_to_centroids(points, order, bounds, centroids):
    """Per voxel g, the index of the point of ``order[bounds[g]:bounds[g + 1]]`` nearest its
    centroid ``centroids[g]`` [3] among points [N, 3]; ties go to the point first in ``order``.
    The squared distance is numpy's: float64, summed x, y, z."""
    nearest = np.empty(bounds.size - 1, np.int64)
    for g in range(nearest.size):
        best, nearest[g] = np.inf, order[bounds[g]]
        for m in range(bounds[g], bounds[g + 1]):
            p = order[m]
            dx = np.float64(points[p, 0]) - centroids[g, 0]
            dy = np.float64(points[p, 1]) - centroids[g, 1]
            dz = np.float64(points[p, 2]) - centroids[g, 2]
            dist = dx * dx + dy * dy + dz * dz
            if dist < best:
                best, nearest[g] = dist, p
    return nearest


def _distinct_count(keys: np.ndarray) -> int:
    """Number of distinct values of ``keys`` [N] (N > 0): a sort and a scan are 20 times faster than
    ``np.unique``'s hash table at the 150k keys of a bisection step (docs/benchmarks.md)."""
    ordered = np.sort(keys)
    return 1 + int(np.count_nonzero(ordered[1:] != ordered[:-1]))
