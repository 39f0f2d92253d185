"""The compiled projection and depth gate of ``PairSamples.rows``: the same samples, bit for bit,
as the plain array arithmetic it replaced, and exact on the analytic box room (a plane's inverse
depth is affine in pixel coordinates, so its bilinear interpolation is exact); ``ratios`` keeps
the samples of the depth gate (no neighbour or crease test), with their log ratios computed
where they land."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.geometry.convention import c2w_gl_to_viewmat
from lhgs.init.scaffold.global_alignment import FrameView, candidate_pairs
from lhgs.init.scaffold.pair_samples import PairSamples
from lhgs.init.scaffold.zbuffer import sample_bilinear_stack
from tests.fixtures.analytic_room import lighthouse_c2w, trace_box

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


def _reference_rows(s: PairSamples, scale, shift, gate, min_fraction, neighbours: bool):
    """The numpy arithmetic of the gate before it was compiled: (kept [P], ok [N], d_j [N]); with
    ``neighbours`` a sample also needs its four neighbours one pixel away inside the image and
    valid (what ``rows`` adds before its crease test)."""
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
        if neighbours:
            ok &= (uv[:, 0] >= 1.5) & (uv[:, 0] <= width - 1.5) & (uv[:, 1] >= 1.5) & (uv[:, 1] <= height - 1.5)
            for step in ([1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]):
                ok &= sample_bilinear_stack(s.inverse, s.valid, s.shapes, fj, np.where(ok[:, None], uv + step, 0.5))[1]
    kept = np.bincount(s.pair[ok], minlength=s.i.size) >= np.maximum(min_fraction * s.sampled, 8)
    return kept, ok & kept[s.pair], d_j


def _scales_and_shifts(views, seed):
    rng = np.random.default_rng(seed)
    scale = np.exp(rng.normal(0.0, 0.2, len(views)))
    scale[5] = np.nan  # an unlinked frame: none of its pairs' samples count
    return scale, rng.normal(0.0, 0.1, len(views))


@pytest.mark.parametrize("gate", [10.0, 0.05])
def test_rows_match_the_array_arithmetic_bit_for_bit(views, gate):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    scale, shift = _scales_and_shifts(views, 4)
    rows = samples.rows(scale, shift, gate, 0.05, samples.trans, np.inf)  # no crease test
    kept, ok, d_j = _reference_rows(samples, scale, shift, gate, 0.05, neighbours=True)
    np.testing.assert_array_equal(rows.kept, kept)
    np.testing.assert_array_equal(rows.pair, samples.pair[ok])
    np.testing.assert_array_equal(rows.prior_j, d_j[ok])
    np.testing.assert_array_equal(rows.q, samples.rotated[ok, 2])
    np.testing.assert_array_equal(rows.tz, samples.trans[samples.pair[ok], 2])
    assert 0 < ok.sum() < ok.size and not np.isin(rows.pair, np.flatnonzero((samples.i == 5) | (samples.j == 5))).any()


@pytest.mark.parametrize("gate", [10.0, 0.05])
def test_ratios_are_the_log_ratios_of_the_consistent_samples_in_place(views, gate):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    scale, shift = _scales_and_shifts(views, 5)
    ratios = samples.ratios(scale, shift, gate, 0.05)
    kept, ok, d_j = _reference_rows(samples, scale, shift, gate, 0.05, neighbours=False)
    np.testing.assert_array_equal(ratios.kept, kept)
    np.testing.assert_array_equal(np.isfinite(ratios.log_ratio), ok)
    fi, fj = samples.frame_i[ok], samples.frame_j[ok]
    carried = samples.q[ok] * (scale[fi] * samples.prior_i[ok] + shift[fi]) + samples.trans[samples.pair[ok], 2]
    np.testing.assert_allclose(ratios.log_ratio[ok], np.log(carried / (scale[fj] * d_j[ok] + shift[fj])), rtol=0,
                               atol=1e-12)


def test_exact_priors_give_zero_log_ratios(views):
    samples = PairSamples(views, candidate_pairs(views, 0.8), stride=2)
    ones, zeros = np.ones(len(views)), np.zeros(len(views))
    ratios = samples.ratios(ones, zeros, 0.05, 0.05)
    assert ratios.kept.sum() >= len(views) - 1  # at least the neighbours of the sweep overlap
    # Depth at scale 1, shift 0 is metric: a plane's samples agree to rounding; only the cells
    # straddling a room edge interpolate across two planes, too few to move a pair's median.
    median = ratios.medians()[ratios.kept]
    np.testing.assert_allclose(median, 0.0, atol=1e-9)
