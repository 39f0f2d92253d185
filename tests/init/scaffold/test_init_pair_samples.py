"""Stacked pair samples: the per-pair median and capped mean agree with numpy's, the stacked bilinear
sampler with scipy's linear interpolation and, padded images included, with the one-image sampler."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from lhgs.init.scaffold.pair_samples import PairRatios
from lhgs.init.scaffold.zbuffer import sample_bilinear, sample_bilinear_stack


def test_pair_medians_and_capped_means_match_numpy_per_pair():
    rng = np.random.default_rng(0)
    start = np.array([0, 60, 60, 130, 200, 209])  # pair 1 has no sample, pair 4 too few to keep
    values = rng.normal(scale=0.2, size=start[-1])
    values[rng.random(values.size) < 0.1] = np.nan
    values[130:200] = np.nan  # pair 3: no consistent sample
    kept = np.array([True, False, True, False, False])
    ratios = PairRatios(kept, values, start)
    runs = [values[a:b] for a, b in zip(start[:-1], start[1:])]
    expected = [np.nanmedian(r) if np.isfinite(r).any() else np.nan for r in runs]
    np.testing.assert_allclose(ratios.medians(), expected, equal_nan=True)
    capped = [np.nanmean(np.minimum(np.abs(r), 0.1)) if k else 0.1 for r, k in zip(runs, kept)]
    np.testing.assert_allclose(ratios.capped_means(0.1), capped, rtol=1e-14)


def test_stacked_bilinear_matches_each_image():
    rng = np.random.default_rng(1)
    sizes = [(6, 9), (4, 5)]  # the second image is padded inside the stack
    images, valid = np.zeros((2, 6, 9)), np.zeros((2, 6, 9), bool)
    singles = []
    for f, (h, w) in enumerate(sizes):
        image, mask = rng.random((h, w)), rng.random((h, w)) > 0.2
        images[f, :h, :w], valid[f, :h, :w] = image, mask
        singles.append((image, mask))
    frame = rng.integers(0, 2, 200)
    uv = rng.random((200, 2)) * np.array(sizes)[frame][:, ::-1]
    value, ok = sample_bilinear_stack(images, valid, np.array(sizes), frame, uv)
    for f, (image, mask) in enumerate(singles):
        ref_value, ref_ok = sample_bilinear(image, mask, uv[frame == f])
        np.testing.assert_allclose(value[frame == f], ref_value)
        # Pixel centres at +0.5; scipy clamps at the border like the sampler.
        expected = map_coordinates(image, [uv[frame == f, 1] - 0.5, uv[frame == f, 0] - 0.5], order=1, mode="nearest")
        np.testing.assert_allclose(value[frame == f], expected, atol=1e-12)
        np.testing.assert_array_equal(ok[frame == f], ref_ok)


def test_bilinear_validity_needs_all_four_neighbours_and_a_finite_position():
    image, valid = np.arange(20.0).reshape(4, 5), np.ones((4, 5), bool)
    valid[1, 2] = False  # pixel centre (2.5, 1.5)
    uv = np.array([[2.5, 1.5], [3.4, 2.4], [3.6, 2.6], [1.6, 0.6], [np.nan, 1.0], [np.inf, 1.0]])
    value, ok = sample_bilinear(image, valid, uv)
    # The cells touching pixel (1, 2) are not valid; (3.6, 2.6) has corners (2..3, 3..4) only.
    np.testing.assert_array_equal(ok, [False, False, True, False, False, False])
    assert value[2] == pytest.approx(5 * 2.1 + 3.1, abs=1e-12)  # image = 5 y + x: exact on an affine image
    assert np.isnan(value[4:]).all()


def test_crease_gate_keeps_only_samples_off_edges_and_corners(tmp_path):
    from lhgs.init.scaffold.global_alignment import FrameView, candidate_pairs
    from lhgs.init.scaffold.pair_samples import PairSamples
    from tests.fixtures.analytic_room import write_room

    capture = write_room(tmp_path)  # exact priors and poses: every residual is interpolation error
    views = [FrameView(capture.prior_depth(i).astype(np.float64), f.intrinsics.K(), f.viewmat, 0.0)
             for i, f in enumerate(capture.frames)]
    samples = PairSamples(views, candidate_pairs(views, 0.8), 4)
    ones, zeros = np.ones(len(views)), np.zeros(len(views))  # the priors as they are
    every = samples.rows(ones, zeros, 0.05, 0.05, samples.trans, np.inf)  # no crease test
    local = samples.rows(ones, zeros, 0.05, 0.05, samples.trans, 0.01)
    log_ratio = lambda r: np.log((r.q * r.prior_i + r.tz) / r.prior_j)  # noqa: E731  (scale 1, shift 0)
    r_every, r_local = np.abs(log_ratio(every)), np.abs(log_ratio(local))
    # Interpolating across a corner of the box mixes two walls: up to a per cent off. Gated, what
    # is left is a crease's just under the 1 % second-difference tolerance (measured 5e-4).
    assert r_every.max() > 5e-3 and r_local.max() < 1e-3
    assert local.pair.size > 0.8 * every.pair.size
    assert local.xy_i.shape == local.xy_j.shape == local.grad_j.shape == (local.pair.size, 2)
