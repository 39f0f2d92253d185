"""Mean-shift plane segmentation: the modes of known clusters, the walls of the box room, and the
compiled kernels against the numpy arithmetic they replaced, bit for bit."""

from __future__ import annotations

import numpy as np

from lhgs.data.capture import Intrinsics
from lhgs.geometry.convention import GL_TO_CV, backproject_zdepth
from lhgs.init.scaffold.mean_shift import assign_to_modes, bin_seeds, mean_shift_modes, squared_distances, squared_norms
from lhgs.init.scaffold.segmentation import SegmentationConfig, plane_features, segment_pixels, segment_planes
from tests.fixtures.analytic_room import lighthouse_c2w, trace_box


def test_mean_shift_finds_the_cluster_centres():
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 1.0], [0.0, 5.0, -2.0]])
    samples = np.concatenate([c + 0.2 * rng.standard_normal((500, 3)) for c in centres])
    modes = mean_shift_modes(samples, 1.0, 20, 3, 10)
    assert len(modes) == 3
    for c in centres:
        assert np.linalg.norm(modes - c, axis=1).min() < 0.05
    labels = assign_to_modes(samples, modes, 2.0)
    assert len(np.unique(labels[:500])) == 1 and len(np.unique(labels)) == 3
    assert (assign_to_modes(np.array([[50.0, 50.0, 50.0]]), modes, 2.0) == -1).all()


def test_box_room_walls_are_separated():
    intr = Intrinsics(80, 60, 40.0, 40.0, 40.0, 30.0)
    K = intr.K()
    for yaw in np.radians([0.0, 40.0, 135.0, 225.0]):
        c2w = lighthouse_c2w(yaw)
        traced = trace_box(c2w, K, intr.height, intr.width)
        points = backproject_zdepth(traced.depth, K).reshape(-1, 3)
        normals = (traced.normals_world @ (c2w[:3, :3] @ GL_TO_CV)).reshape(-1, 3)  # world -> OpenCV camera
        seg = segment_planes(points, normals, np.ones(len(points), bool), SegmentationConfig())
        truth = traced.surface.ravel()
        labelled = seg.labels >= 0
        assert labelled.mean() > 0.95
        # purity: each segment's share of its majority wall, weighted by size
        majority = sum(np.bincount(truth[seg.labels == k]).max() for k in range(seg.count))
        assert majority / labelled.sum() > 0.95
        assert seg.count >= len(np.unique(truth[np.bincount(truth, minlength=6)[truth] > 0.01 * truth.size]))


def test_bin_seeds_match_numpy_unique_rows():
    # The lexsort scan must give np.unique(axis=0)'s bins in its order: the seeds' order decides
    # ties in the greedy mode merge.
    rng = np.random.default_rng(7)
    for size in (1, 2, 50, 3000):
        samples = (rng.normal(size=(size, 4)) * 2.5).astype(np.float32)
        bins, counts = np.unique(np.floor(samples / 0.7).astype(np.int64), axis=0, return_counts=True)
        expected = ((bins[counts >= 2] + 0.5) * 0.7).astype(np.float32)
        np.testing.assert_array_equal(bin_seeds(samples, 0.7, 2), expected)
    assert bin_seeds(np.zeros((0, 4), np.float32), 0.7, 2).shape == (0, 4)


def _numpy_features(points, normals, cfg):
    """The numpy arithmetic ``plane_features`` computed before it was compiled (valid pixels only)."""
    offset = -(normals * points).sum(1)
    median_depth = max(float(np.median(points[:, 2])), 1e-12)
    return np.concatenate([normals / cfg.normal_bandwidth, (offset / (median_depth * cfg.offset_bandwidth))[:, None]],
                          axis=1).astype(np.float32)


def test_plane_features_match_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(11)
    points = rng.normal(0.0, 2.0, (5000, 3)) + [0.0, 0.0, 3.0]
    normals = rng.normal(size=points.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    valid = rng.random(5000) > 0.3
    cfg = SegmentationConfig(normal_bandwidth=0.37, offset_bandwidth=0.13)
    np.testing.assert_array_equal(plane_features(points, normals, valid, cfg),
                                  _numpy_features(points[valid], normals[valid], cfg))


def test_compiled_distances_match_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(12)
    for dtype in (np.float32, np.float64):
        for width in range(1, 10):  # numpy sums rows of 8 and more pairwise: those stay numpy's
            a = (rng.normal(size=(3000, width)) * rng.uniform(0.01, 100.0, (3000, 1))).astype(dtype)
            np.testing.assert_array_equal(squared_norms(a), (a * a).sum(1))
        a, b = rng.normal(size=(40, 4)).astype(dtype), rng.normal(size=(3000, 4)).astype(dtype)
        b[:40] = a  # zero distances, where the clamp of rounding below zero matters
        reference = np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0)
        np.testing.assert_array_equal(squared_distances(a, b), reference)
        np.testing.assert_array_equal(squared_distances(a, b, scale=-0.37), -reference * 0.37)


def test_assignment_matches_numpy_argmin_with_ties_and_nan():
    rng = np.random.default_rng(13)
    features = rng.normal(size=(4000, 4)).astype(np.float32)
    modes = np.concatenate([features[:3], features[:1]])  # a repeated mode: ties go to the first
    features[::17, 2] = np.nan
    d2 = np.maximum((features * features).sum(1)[:, None] + (modes * modes).sum(1)[None, :] - 2.0 * features @ modes.T,
                    0.0)
    expected = d2.argmin(1)
    expected[d2[np.arange(len(features)), expected] > 1.5**2] = -1
    labels = assign_to_modes(features, modes, 1.5)
    np.testing.assert_array_equal(labels, expected)
    assert (labels == 3).sum() == 0 and (labels == -1).any() and (labels >= 0).any()


def test_segment_pixels_are_the_per_label_index_sets():
    rng = np.random.default_rng(2)
    labels = rng.integers(-1, 6, 5000)
    labels[labels == 3] = 4  # a label without pixels is left out
    got = segment_pixels(labels)
    assert [label for label, _ in got] == [0, 1, 2, 4, 5]
    for label, pixels in got:
        np.testing.assert_array_equal(pixels, np.flatnonzero(labels == label))
    assert segment_pixels(np.full(10, -1)) == []
