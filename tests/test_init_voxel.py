"""Voxel downsampling to a target count: a known answer on a regular grid of points."""

from __future__ import annotations

import numpy as np

from lhgs.init.voxel import downsample_to_count, voxel_keys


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
