"""Metric scale search: exact recovery of a known global prior scale on the analytic box room,
and the profile's minimum at the truth."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.scaffold.assembly import PlaneScaffold
from lhgs.init.scaffold.global_alignment import FrameView, GlobalAlignmentConfig
from lhgs.init.scaffold.metric_scale import MetricScaleConfig, _golden_section, estimate_metric_scale
from tests.analytic_room import box_distance, write_room

PRIOR_FACTOR = 2.5  # every prior is the exact depth times this: the metric scale is 1 / 2.5


@pytest.fixture(scope="module")
def scaled(tmp_path_factory):
    capture = write_room(tmp_path_factory.mktemp("scaled"), prior_depth=lambda i, z: PRIOR_FACTOR * z)
    return capture, PlaneScaffold().run(capture)


def test_scaled_exact_priors_recover_the_metric_scale(scaled):
    _, result = scaled
    # Exact priors: the parallax is consistent only at the true scale, and the search resolves
    # its minimum to 0.618 ** 10 of a 1.5 ** 2 bracket (0.7 %); 2 % leaves room for the
    # pixel-centre sampling of the pairs.
    assert result.stats["metric_scale"] == pytest.approx(1.0 / PRIOR_FACTOR, rel=0.02)
    np.testing.assert_allclose(result.stats["frame_scale"], 1.0 / PRIOR_FACTOR, rtol=0.02)


def test_scaled_exact_priors_give_a_metric_scaffold(scaled):
    _, result = scaled
    # Without the search the scaffold would sit 2.5 times too far from every camera (metres off).
    dist = box_distance(result.points.means.astype(np.float64))
    assert np.median(dist) < 0.01


def test_switched_off_keeps_frame_zero_scale(scaled):
    capture, _ = scaled
    stats = PlaneScaffold(metric_scale=False).run(capture).stats
    assert stats["metric_scale"] == 1.0 and stats["frame_scale"][0] == 1.0


def test_search_on_another_grid_finds_the_same_scale(scaled):
    capture, _ = scaled
    # Zero shift: the priors are exact up to the factor, so every frame's planar shift is 0.
    views = [FrameView(capture.prior_depth(i).astype(np.float64), f.intrinsics.K(), f.viewmat, 0.0)
             for i, f in enumerate(capture.frames)]
    found = estimate_metric_scale(views, GlobalAlignmentConfig(),
                                  MetricScaleConfig(min_scale=0.1, max_scale=1.0, grid_points=5))
    assert found.scale == pytest.approx(1.0 / PRIOR_FACTOR, rel=0.02) and found.pairs > 20
    # At the truth the exact priors agree to the sampling error; at 1.5 times off they do not.
    off = estimate_metric_scale(views, GlobalAlignmentConfig(),
                                MetricScaleConfig(min_scale=0.6, max_scale=1.0, grid_points=3, refine_steps=0))
    assert found.inconsistency < 0.2 * off.inconsistency


def test_a_fixed_factor_replaces_the_search(scaled):
    capture, _ = scaled
    # The true factor given: the scaffold is metric without searching; a wrong one is used as given.
    stats = PlaneScaffold(metric=MetricScaleConfig(fixed=1.0 / PRIOR_FACTOR)).run(capture).stats
    assert stats["metric_scale"] == 1.0 / PRIOR_FACTOR
    np.testing.assert_allclose(stats["frame_scale"][0], 1.0 / PRIOR_FACTOR, rtol=1e-4)  # the warps refine it a little
    wrong = PlaneScaffold(metric=MetricScaleConfig(fixed=0.3)).run(capture).stats
    assert wrong["metric_scale"] == 0.3 and wrong["frame_scale"][0] == pytest.approx(0.3, rel=1e-2)
    with pytest.raises(ValueError, match="fixed = -1"):
        MetricScaleConfig(fixed=-1.0).validate()


def test_golden_section_finds_a_parabola_minimum():
    assert _golden_section(lambda x: (x - 0.3) ** 2, -1.0, 2.0, 30) == pytest.approx(0.3, abs=1e-5)


def test_unobservable_scale_keeps_frame_zero(tmp_path):
    # 45-degree steps: each pair shares one wall, and a single plane absorbs any global scale
    # into the per-frame scales, so the profile is flat and frame 0's exact prior must stand.
    stats = PlaneScaffold().run(write_room(tmp_path, n_frames=8, width=48, height=36)).stats
    assert stats["metric_scale"] == 1.0
    np.testing.assert_allclose(stats["frame_scale"], 1.0, rtol=1e-3)
