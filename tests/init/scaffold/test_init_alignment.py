"""Scale-and-shift fits: closed form, the L1 optimum under outliers, and singular priors."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.scaffold.depth_alignment import fit_l1, fit_l1_shift, fit_least_squares, is_singular


def test_least_squares_is_exact_on_affine_data():
    prior = np.linspace(0.5, 3.0, 100)
    assert np.allclose(fit_least_squares(prior, 1.7 * prior - 0.3), (1.7, -0.3))


def test_l1_ignores_a_third_of_gross_outliers():
    rng = np.random.default_rng(0)
    prior = rng.uniform(1.0, 4.0, 3000)
    target = 0.8 * prior + 0.25
    bad = rng.random(3000) < 0.3
    target[bad] += rng.uniform(-2.0, 0.5, bad.sum())  # occluders in front, a few behind
    lsq = fit_least_squares(prior, target)
    assert abs(lsq[0] - 0.8) > 0.01  # least squares is pulled away ...
    scale, shift = fit_l1(prior, target, lsq, 20)
    assert abs(scale - 0.8) < 1e-4 * 0.8 and abs(shift - 0.25) < 1e-3  # ... L1 is not


def test_singular_prior_and_shift_only_fit():
    assert is_singular(np.full(50, 2.0), 1e-3)
    assert not is_singular(np.linspace(1, 2, 50), 1e-3)
    target = np.r_[np.full(60, 3.0), np.full(40, 9.0)]
    assert fit_l1_shift(np.full(100, 2.0), target, 1.0) == 1.0  # the median residual


def test_planar_shift_straightens_an_oblique_wall():
    from lhgs.geometry.convention import backproject_zdepth
    from lhgs.init.scaffold.planar_shift import ShiftConfig, fit_planar_shift

    K = np.array([[40.0, 0.0, 40.0], [0.0, 40.0, 30.0], [0.0, 0.0, 1.0]])
    rays = backproject_zdepth(np.ones((60, 80)), K).reshape(-1, 3)
    normal = np.array([0.6, 0.0, -0.8])  # a wall turned 37 degrees, facing the camera
    depth = -2.0 / (rays @ normal)  # n . X = -2 m
    labels = np.zeros(len(rays), dtype=np.int64)
    fit = fit_planar_shift(depth + 0.3, labels, rays, np.tile(normal, (len(rays), 1)), ShiftConfig())
    assert fit.trusted(ShiftConfig().min_total_spread) and fit.shift == pytest.approx(-0.3, abs=1e-6)
    flat = fit_planar_shift(np.full(len(rays), 2.0), labels, rays, np.tile([0.0, 0.0, -1.0], (len(rays), 1)),
                            ShiftConfig())
    assert not flat.trusted(ShiftConfig().min_reference_spread)  # a wall seen straight on cannot fix a shift


def test_a_nearly_frontal_wall_fixes_the_first_frames_shift_only():
    from lhgs.geometry.convention import backproject_zdepth
    from lhgs.init.scaffold.planar_shift import ShiftConfig, fit_planar_shift

    K = np.array([[40.0, 0.0, 40.0], [0.0, 40.0, 30.0], [0.0, 0.0, 1.0]])
    rays = backproject_zdepth(np.ones((60, 80)), K).reshape(-1, 3)
    normal = np.array([np.sin(np.radians(8.0)), 0.0, -np.cos(np.radians(8.0))])  # turned 8 degrees
    fit = fit_planar_shift(-2.0 / (rays @ normal) + 0.3, np.zeros(len(rays), np.int64), rays,
                           np.tile(normal, (len(rays), 1)), ShiftConfig())
    assert fit.shift == pytest.approx(-0.3, abs=1e-6)  # exact without noise, but a smooth prior wave would dominate it
    assert fit.spread == pytest.approx(0.08, abs=0.005)
    assert fit.trusted(ShiftConfig().min_reference_spread) and not fit.trusted(ShiftConfig().min_total_spread)


def test_planar_shift_that_leaves_negative_depths_is_not_trusted():
    from lhgs.geometry.convention import backproject_zdepth
    from lhgs.init.scaffold.planar_shift import ShiftConfig, fit_planar_shift

    K = np.array([[40.0, 0.0, 40.0], [0.0, 40.0, 30.0], [0.0, 0.0, 1.0]])
    rays = backproject_zdepth(np.ones((60, 80)), K).reshape(-1, 3)
    normal = np.array([0.6, 0.0, -0.8])
    prior = -2.0 / (rays @ normal) + 0.3  # the oblique wall of the test above, shift -0.3
    labels = np.zeros(len(rays), dtype=np.int64)
    normals = np.tile(normal, (len(rays), 1))
    rng = np.random.default_rng(1)
    for share, trusted in ((0.003, True), (0.05, False)):
        corrupted = prior.copy()
        corrupted[rng.random(len(prior)) < share] = 0.1  # positive prior, but below -shift: depth < 0
        fit = fit_planar_shift(corrupted, labels, rays, normals, ShiftConfig())
        assert fit.shift == pytest.approx(-0.3, abs=0.02)  # Huber keeps the shift of the wall ...
        # ... but more than 1 % of its pixels would lie behind the camera
        assert fit.trusted(ShiftConfig().min_total_spread) is trusted
