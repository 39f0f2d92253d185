"""Metric scale search: exact recovery of a known global prior scale on the analytic box room,
the profile's minimum at the truth, and a scale that no single frame's prior decides."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.scaffold.assembly import PlaneScaffold
from lhgs.init.scaffold.global_alignment import FrameView, GlobalAlignmentConfig
from lhgs.init.scaffold.metric_scale import MetricScaleConfig, _golden_section, estimate_metric_scale
from tests.fixtures.analytic_room import box_distance, box_scale, write_room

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


def test_the_interval_says_how_far_the_parallax_pins_the_scale(scaled, tmp_path):
    _, result = scaled
    low, high = result.stats["metric_scale_interval"]
    assert low <= result.stats["metric_scale"] <= high and high / low < 1.1  # exact priors: a sharp minimum
    flat = PlaneScaffold().run(write_room(tmp_path, n_frames=8, width=48, height=36)).stats  # one wall per pair
    low, high = flat["metric_scale_interval"]
    assert low <= flat["metric_scale"] <= high and high / low > 2.0


def test_scaled_exact_priors_give_a_metric_scaffold(scaled):
    _, result = scaled
    # Without the search the scaffold would sit 2.5 times too far from every camera (metres off).
    dist = box_distance(result.points.means.astype(np.float64))
    assert np.median(dist) < 0.01


def test_switched_off_keeps_the_priors_scale_on_the_gauge(scaled):
    capture, _ = scaled
    # Every prior is off by the same factor: without the search the scaffold keeps it, on the
    # frames' gauge and on the paper's, where frame 0's alignment is its prior as it is.
    joint = PlaneScaffold(metric_scale=False).run(capture)
    assert joint.stats["metric_scale"] == 1.0
    paper = PlaneScaffold(metric_scale=False, global_alignment=GlobalAlignmentConfig(gauge="first_frame")).run(capture)
    assert paper.stats["frame_scale"][0] == 1.0
    joint_scale, paper_scale = (box_scale(r.points.means.astype(np.float64)) for r in (joint, paper))
    assert joint_scale == pytest.approx(paper_scale, rel=0.01) and joint_scale > 2.0  # 2.5 about the cameras


BEND = 1.25  # frame 0's prior: the exact depth times 1.25, tilted by a further +-10 % across the image


def _bent_first_frame(i: int, z: np.ndarray) -> np.ndarray:
    if i:
        return z
    ramp = np.linspace(-1.0, 1.0, z.shape[1])[None, :]
    return BEND * z * np.exp(0.1 * ramp)


@pytest.fixture(scope="module")
def bent(tmp_path_factory):
    return write_room(tmp_path_factory.mktemp("bent"), prior_depth=_bent_first_frame)


@pytest.mark.parametrize("metric_scale", [False, True])
def test_a_bent_first_frame_does_not_set_the_scale(bent, metric_scale):
    # Metric priors but frame 0's, scaled and tilted. The frames' gauge leaves the scaffold metric
    # (frame 0 alone is rescaled, its tilt taken by its warp), with the search or without; with
    # the paper's gauge every frame inherits frame 0's 25 % (without the search).
    joint = PlaneScaffold(metric_scale=metric_scale).run(bent).points.means.astype(np.float64)
    # Measured: 0.999 with the priors' scale kept, 1.016 searched (the parallax profile's
    # minimum, pulled a little by frame 0's tilt; its interval 0.97-1.09).
    assert box_scale(joint) == pytest.approx(1.0, rel=0.02)
    assert np.median(box_distance(joint)) < (0.04 if metric_scale else 0.01)
    if not metric_scale:
        paper = PlaneScaffold(metric_scale=False, global_alignment=GlobalAlignmentConfig(gauge="first_frame"))
        assert box_scale(paper.run(bent).points.means.astype(np.float64)) > 1.1


def test_an_unknown_gauge_is_refused():
    with pytest.raises(ValueError, match="gauge = 'frame0'"):
        GlobalAlignmentConfig(gauge="frame0").validate()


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


def test_unobservable_scale_keeps_metric_priors_and_says_so(tmp_path):
    # 45-degree steps: each pair shares one wall, and a single plane absorbs any global scale
    # into the per-frame scales, so the profile is flat: the interval spans most of the range.
    # Priors declared metric then keep their scale; undeclared ones carry no unit to keep.
    capture = write_room(tmp_path, n_frames=8, width=48, height=36, metric_priors=True)
    assert capture.prior_depth_metric
    declared = PlaneScaffold().run(capture).stats
    assert declared["metric_scale"] == 1.0
    np.testing.assert_allclose(declared["frame_scale"], 1.0, rtol=1e-3)
    low, high = declared["metric_scale_interval"]
    assert low <= 1.0 <= high and high / low > 2.0


@pytest.mark.parametrize("units", [0.05, 40.0])
def test_the_found_scale_does_not_depend_on_the_priors_units(scaled, tmp_path, units):
    # The scaled room's exact priors in other units, far outside the search's range about 1:
    # the grid is centred on a nominal depth, so the scaffold is the same, metric.
    capture = write_room(tmp_path, prior_depth=lambda i, z: units * PRIOR_FACTOR * z)
    result = PlaneScaffold().run(capture)
    assert result.stats["metric_scale"] * units == pytest.approx(scaled[1].stats["metric_scale"], rel=1e-6)
    np.testing.assert_allclose(result.points.means, scaled[1].points.means, rtol=1e-5, atol=1e-5)
