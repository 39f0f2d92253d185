"""Voxel downsampling to a target count: a known answer on a regular grid of points, and the
compiled keys and representatives against the numpy arithmetic they replaced, bit for bit."""

from __future__ import annotations

import numpy as np

from lhgs.init.voxel import downsample_to_count, voxel_keys, voxel_representatives


def test_grid_downsamples_to_the_occupied_voxel_count():
    # 20 x 20 x 20 points 1 cm apart (19 cm per side): a voxel just over 1.9 cm puts the last
    # point of each axis in the 10th cell, 1,000 voxels in all; at 1.9 cm or less it opens an 11th.
    axis = np.arange(20) * 0.01
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    points = np.random.default_rng(5).permutation(points)  # the count must not rely on the order
    keep, voxel_m = downsample_to_count(points, 1000)
    assert keep.size == 1000 == np.unique(voxel_keys(points, voxel_m)).size
    assert 0.019 < voxel_m < 0.019 * 1.002  # the smallest size that reaches the target, to 0.1 %
    assert np.unique(voxel_keys(points[keep], voxel_m)).size == 1000  # one point per voxel


def test_few_points_are_kept_whole():
    points = np.random.default_rng(6).random((50, 3))
    keep, voxel_m = downsample_to_count(points, 50)
    np.testing.assert_array_equal(keep, np.arange(50))
    assert voxel_m is None


def _numpy_keys(points, voxel_m):
    """The numpy arithmetic ``voxel_keys`` computed before it was compiled."""
    cells = np.floor((points - points.min(0)) / voxel_m).astype(np.int64)
    dims = cells.max(0) + 1
    return (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]


def _numpy_representatives(points, voxel_m):
    """The numpy arithmetic ``voxel_representatives`` computed before it was compiled."""
    keys = _numpy_keys(points, voxel_m)
    order = np.argsort(keys, kind="stable")
    starts = np.flatnonzero(np.r_[True, keys[order][1:] != keys[order][:-1]])
    counts = np.diff(np.r_[starts, len(keys)])
    centroids = np.add.reduceat(points[order], starts, axis=0) / counts[:, None]
    dist = ((points[order] - np.repeat(centroids, counts, axis=0)) ** 2).sum(1)
    nearest = np.lexsort((dist, np.repeat(np.arange(len(starts)), counts)))
    return order[nearest[starts]]


def test_compiled_voxels_match_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(7)
    for dtype in (np.float32, np.float64):
        points = (rng.normal(0.0, 2.0, (20_000, 3)) + [5.0, -3.0, 1.0]).astype(dtype)
        points[::5] = points[1::5]  # coincident points: equal distances, the tie rule decides
        for voxel_m in (0.01, 0.1, 0.77):
            np.testing.assert_array_equal(voxel_keys(points, voxel_m), _numpy_keys(points, voxel_m))
            np.testing.assert_array_equal(voxel_representatives(points, voxel_m),
                                          _numpy_representatives(points, voxel_m))
