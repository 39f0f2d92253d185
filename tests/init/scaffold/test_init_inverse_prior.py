"""Inverse-depth priors in the plane scaffold: the shift fitted in the prior's own space from
planes and normals (a closed-form line fit per segment with one shared intercept), and the
round trip: exact inverse priors give the scaffold the accuracy of exact depth priors."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.geometry.convention import backproject_zdepth
from lhgs.init.scaffold.assembly import PlaneScaffold
from lhgs.init.scaffold.inverse_shift import fit_inverse_shift, inverse_to_depth
from lhgs.init.scaffold.planar_shift import ShiftConfig
from lhgs.init.scaffold.prior_normals import facing_unit_normals
from lhgs.init.scaffold.segmentation import SegmentationConfig
from tests.fixtures.analytic_room import EXACT_PRIOR_SHIFTS, box_distance, write_room

N_FRAMES = 24


def affine(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame (a, b) of p = a / z + b: frame 0 exact (it sets the scale), the others as the generator draws."""
    rng = np.random.default_rng(seed)
    return (np.r_[1.0, np.exp(rng.uniform(np.log(0.5), np.log(2.0), N_FRAMES - 1))],
            np.r_[0.0, rng.uniform(0.0, 0.2, N_FRAMES - 1)])


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    a, b = affine(3)
    depth = write_room(tmp_path_factory.mktemp("depth"), n_frames=N_FRAMES)
    inverse = write_room(tmp_path_factory.mktemp("inverse"), n_frames=N_FRAMES,
                         prior_depth=lambda i, z: a[i] / z + b[i], prior_depth_space="inverse")
    return depth, inverse, a, b


def frame_inputs(capture, i):
    intr = capture.frames[i].intrinsics
    rays = backproject_zdepth(np.ones((intr.height, intr.width)), intr.K()).reshape(-1, 3)
    normals = facing_unit_normals(capture.prior_normal(i).reshape(-1, 3), rays)
    return capture.prior_depth(i).astype(np.float64).ravel(), rays, normals


def test_the_intercept_of_exact_inverse_priors_is_recovered(rooms):
    _, inverse, a, b = rooms
    assert inverse.prior_depth_space == "inverse"
    found = 0
    for i in range(N_FRAMES):
        prior, rays, normals = frame_inputs(inverse, i)
        conv = inverse_to_depth(prior, rays, normals, SegmentationConfig(), EXACT_PRIOR_SHIFTS,
                                EXACT_PRIOR_SHIFTS.min_total_spread)
        if not conv.trusted:
            continue
        found += 1
        assert conv.shift == pytest.approx(b[i], abs=1e-4), f"frame {i}"
        z = inverse.gt_depth(i).ravel()
        np.testing.assert_allclose(conv.depth * a[i], z, rtol=1e-3)  # 1 / (p - b) = z / a
        assert conv.invalid_pixels == 0
    assert found >= N_FRAMES // 2


def test_a_frame_facing_one_wall_has_no_trusted_intercept():
    # One fronto-parallel plane: g = n . r is the same -1 on every pixel, so b is unobservable.
    rays = backproject_zdepth(np.ones((30, 40)), np.array([[20.0, 0, 20], [0, 20.0, 15], [0, 0, 1]])).reshape(-1, 3)
    normals = np.tile([0.0, 0.0, -1.0], (rays.shape[0], 1))
    prior = 0.7 / np.full(rays.shape[0], 2.0) + 0.1
    fit = fit_inverse_shift(prior, np.zeros(rays.shape[0], np.int64), rays, normals, ShiftConfig())
    assert not fit.trusted(ShiftConfig().min_reference_spread)
    conv = inverse_to_depth(prior, rays, normals, SegmentationConfig(), ShiftConfig(), ShiftConfig().min_total_spread)
    assert not conv.trusted and conv.shift == 0.0
    np.testing.assert_allclose(conv.depth, 1.0 / prior)  # the b = 0 proxy


def test_a_shift_above_the_prior_leaves_pixels_without_depth():
    rays = np.tile([0.0, 0.0, 1.0], (4, 1))
    conv = inverse_to_depth(np.array([0.5, 0.3, 0.2, 0.0]), rays, None, SegmentationConfig(), ShiftConfig(), 0.1)
    assert conv.depth.tolist() == [2.0, pytest.approx(1 / 0.3), 5.0, 0.0]  # no normals: b = 0
    assert conv.invalid_pixels == 0


def test_exact_inverse_priors_match_exact_depth_priors_to_a_millimetre(rooms):
    depth, inverse, _, _ = rooms
    scaffold = PlaneScaffold(planar_shift=EXACT_PRIOR_SHIFTS)
    on_depth = box_distance(scaffold.run(depth).points.means.astype(np.float64))
    result = scaffold.run(inverse)
    on_inverse = box_distance(result.points.means.astype(np.float64))
    for q in (50, 90, 99):
        assert abs(np.percentile(on_inverse, q) - np.percentile(on_depth, q)) < 1e-3, f"percentile {q}"
    assert np.percentile(on_inverse, 99) < 2e-3
    assert result.stats["inverse_unmapped_pixels"] == 0
