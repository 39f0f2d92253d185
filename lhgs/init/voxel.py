"""Voxel downsampling of a point set to a target count (PAPER_FACTS §1 step 5)."""

from __future__ import annotations

import numpy as np

# The voxel size is bisected geometrically between these shares of the cloud's extent; 14
# steps pin it to 0.1 % (a factor of 1e5 ** 2 ** -14), below any use of an exact count.
_SMALLEST_VOXEL_SHARE = 1e-5
_BISECTION_STEPS = 14


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Integer voxel index [N] of points [N, 3] (metres) on a grid of side ``voxel_m``."""
    cells = np.floor((points - points.min(0)) / voxel_m).astype(np.int64)
    dims = cells.max(0) + 1
    return (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]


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
    centroids = np.add.reduceat(points[order], starts, axis=0) / counts[:, None]
    dist = ((points[order] - np.repeat(centroids, counts, axis=0)) ** 2).sum(1)
    group = np.repeat(np.arange(len(starts)), counts)
    nearest = np.lexsort((dist, group))  # by group, then distance: the first of each group wins
    return order[nearest[starts]]


def downsample_to_count(points: np.ndarray, target: int) -> tuple[np.ndarray, float | None]:
    """Indices of at most ``target`` points [N, 3] and the voxel size (metres) that gave them,
    the smallest size that does (None: no downsampling needed)."""
    if len(points) <= target:
        return np.arange(len(points)), None
    hi = float(np.ptp(points, axis=0).max()) + 1e-9
    lo = hi * _SMALLEST_VOXEL_SHARE
    for _ in range(_BISECTION_STEPS):
        mid = float(np.sqrt(lo * hi))
        if _distinct_count(voxel_keys(points, mid)) > target:
            lo = mid
        else:
            hi = mid
    return np.sort(voxel_representatives(points, hi)), hi


def _distinct_count(keys: np.ndarray) -> int:
    """Number of distinct values of ``keys`` [N] (N > 0): a sort and a scan are 20 times faster than
    ``np.unique``'s hash table at the 150k keys of a bisection step (docs/benchmarks.md)."""
    ordered = np.sort(keys)
    return 1 + int(np.count_nonzero(ordered[1:] != ordered[:-1]))
