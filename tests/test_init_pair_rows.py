"""The compiled projection and depth gate of ``PairSamples.rows``: the same samples, bit for bit,
as the plain array arithmetic it replaced, and exact on the analytic box room (a plane's inverse
depth is affine in pixel coordinates, so its bilinear interpolation is exact); ``ratios`` keeps
the same samples, with their log ratios computed where they land."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.geometry.convention import c2w_gl_to_viewmat
from lhgs.init.global_alignment import FrameView, candidate_pairs
from lhgs.init.pair_samples import PairSamples
from lhgs.init.zbuffer import sample_bilinear_stack
from tests.analytic_room import lighthouse_c2w, trace_box

H, W = 30, 40
K = np.array([[32.0, 0.0, 20.0], [0.0, 32.0, 15.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def views():
    rng = np.random.default_rng(3)
    out = []
    for yaw in np.linspace(0.0, 1.2, 7):
        c2w = lighthouse_c2w(yaw)
        prior = trace_box(c2w, K, H, W).depth
        prior[rng.random(prior.shape) < 0.05] = 0.0  # holes: their bilinear cells are not valid
        out.append(FrameView(prior, K, c2w_gl_to_viewmat(c2w), float("nan")))
    return out


def log_ratios(rows, scale, shift):
    """[N] the rows' log depth ratios from the scales and shifts [F] (depth = scale * prior + shift)."""
    fi, fj = rows.frame_i, rows.frame_j
    return np.log(rows.q * (scale[fi] * rows.prior_i + shift[fi]) + rows.tz) - np.log(scale[fj] * rows.prior_j + shift[fj])


def _reference_rows(s: PairSamples, scale, shift, gate, min_fraction):
    """The numpy arithmetic ``rows`` computed before it was compiled: (kept [P], ok [N], d_j [N])."""
    fi, fj = s.frame_i, s.frame_j
    with np.errstate(invalid="ignore", divide="ignore"):
        z_i = scale[fi] * s.prior_i + shift[fi]
        cam = s.rotated * z_i[:, None] + s.trans[s.pair]
        ok = np.isfinite(scale[fi]) & np.isfinite(scale[fj]) & (z_i > 0) & (cam[:, 2] > 1e-6)
        fx, fy, cx, cy = s.intrinsics[s.pair].T
        uv = np.stack([fx * cam[:, 0] / cam[:, 2] + cx, fy * cam[:, 1] / cam[:, 2] + cy], axis=1)
        height, width = s.shapes[fj].T
        ok &= (uv[:, 0] >= 0.5) & (uv[:, 0] <= width - 0.5) & (uv[:, 1] >= 0.5) & (uv[:, 1] <= height - 0.5)
        inv_j, ok_j = sample_bilinear_stack(s.inverse, s.valid, s.shapes, fj, np.where(ok[:, None], uv, 0.5))
        d_j = 1.0 / np.where(ok_j, inv_j, 1.0)
        z_j = scale[fj] * d_j + shift[fj]
        ok &= ok_j & (z_j > 0) & (np.abs(cam[:, 2] - z_j) <= gate * z_j)
    kept = np.bincount(s.pair[ok], minlength=s.i.size) >= np.maximum(min_fraction * s.sampled, 8)
    return kept, ok & kept[s.pair], d_j


@pytest.mark.parametrize("gate", [10.0, 0.05])
def test_rows_match_the_array_arithmetic_bit_for_bit(views, gate):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    rng = np.random.default_rng(4)
    scale = np.exp(rng.normal(0.0, 0.2, len(views)))
    scale[5] = np.nan  # an unlinked frame: none of its pairs' samples count
    shift = rng.normal(0.0, 0.1, len(views))
    rows = samples.rows(scale, shift, gate, 0.05)
    kept, ok, d_j = _reference_rows(samples, scale, shift, gate, 0.05)
    np.testing.assert_array_equal(rows.kept, kept)
    np.testing.assert_array_equal(rows.pair, samples.pair[ok])
    np.testing.assert_array_equal(rows.prior_j, d_j[ok])
    np.testing.assert_array_equal(rows.q, samples.rotated[ok, 2])
    np.testing.assert_array_equal(rows.tz, samples.trans[samples.pair[ok], 2])
    assert 0 < ok.sum() < ok.size and not np.isin(rows.pair, np.flatnonzero((samples.i == 5) | (samples.j == 5))).any()


def test_exact_priors_give_zero_log_ratios(views):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    ones, zeros = np.ones(len(views)), np.zeros(len(views))
    rows = samples.rows(ones, zeros, 0.05, 0.05)
    assert rows.kept.sum() >= len(views) - 1  # at least the neighbours of the sweep overlap
    # Depth at scale 1, shift 0 is metric: a plane's samples agree to rounding; only the cells
    # straddling a room edge interpolate across two planes, too few to move a pair's median.
    median = samples.ratios(ones, zeros, 0.05, 0.05).medians()[rows.kept]
    np.testing.assert_allclose(median, 0.0, atol=1e-9)


@pytest.mark.parametrize("gate", [10.0, 0.05])
def test_ratios_are_the_log_ratios_of_the_rows_in_place(views, gate):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    rng = np.random.default_rng(5)
    scale = np.exp(rng.normal(0.0, 0.2, len(views)))
    scale[5] = np.nan
    shift = rng.normal(0.0, 0.1, len(views))
    rows = samples.rows(scale, shift, gate, 0.05)
    ratios = samples.ratios(scale, shift, gate, 0.05)
    np.testing.assert_array_equal(ratios.kept, rows.kept)
    kept_samples = np.flatnonzero(np.isfinite(ratios.log_ratio))
    np.testing.assert_array_equal(samples.pair[kept_samples], rows.pair)  # the same samples, in order
    np.testing.assert_allclose(ratios.log_ratio[kept_samples], log_ratios(rows, scale, shift), rtol=0, atol=1e-12)
