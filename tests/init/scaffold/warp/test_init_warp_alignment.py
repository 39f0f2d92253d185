"""Joint warp alignment on the analytic box room: exact inputs stay exact, per-frame prior warps
are removed, and drifting device centres are partly recovered and stop bending the depths."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.scaffold.assembly import PlaneScaffold, _ScaffoldStats
from lhgs.init.scaffold.warp.alignment import WarpAlignmentConfig, refine_with_warps
from tests.fixtures.analytic_room import EXACT_PRIOR_SHIFTS, warped_prior, write_room


def _inputs(capture, scaffold: PlaneScaffold):
    """The scaffold's prepared frames, global alignment and plane samples."""
    frames = [scaffold._prepare(capture, i, True, _ScaffoldStats()) for i in capture.train_indices]
    solved = scaffold._align([f.view for f in frames], _ScaffoldStats(), capture.prior_depth_metric)
    segments = [s for k, f in enumerate(frames)
                for s in scaffold._plane_samples(k, f, solved.scale[k], solved.shift[k])]
    return frames, solved, segments


def _log_errors(capture, frames, depth_of) -> list[np.ndarray]:
    """Per frame [n]: log(estimated / true depth) over the pixels valid in both."""
    out = []
    for k, (i, frame) in enumerate(zip(capture.train_indices, frames)):
        true = capture.gt_depth(i).astype(np.float64).ravel()
        z = depth_of(k, frame)
        ok = (true > 0) & (z > 0)
        out.append(np.log(z[ok] / true[ok]))
    return out


def test_exact_inputs_stay_exact(tmp_path):
    capture = write_room(tmp_path)
    scaffold = PlaneScaffold(metric_scale=False)
    frames, solved, segments = _inputs(capture, scaffold)
    warped = refine_with_warps([f.view for f in frames], solved, scaffold.global_alignment, WarpAlignmentConfig(), None,
                               segments)
    # The start is exact to its sampling (scales 1 +- 5e-6): the refinement stays there, its
    # depths within 0.01 % (0.2 mm at 2 m) and its centres within 0.1 mm.
    logs = _log_errors(capture, frames, lambda k, f: warped.depth(k, f.prior, f.rays[:, :2]))
    assert max(np.abs(v).max() for v in logs) < 1e-4
    assert np.abs(warped.centre_correction_m).max() < 1e-4


@pytest.mark.parametrize("fix_reference", [True, False])
def test_per_frame_warps_are_removed(tmp_path, fix_reference):
    # A 2 % wave along each frame's width (frame 0 exact), the kind one scale per frame cannot
    # follow. Measured: the spread within a frame drops from 0.8 % to 0.15 %; the frames' biases
    # are 0.3 % (the mean depth held) and 0.5 % (frame 0 held), a quarter of the wave.
    capture = write_room(tmp_path, prior_depth=warped_prior(0.02))
    scaffold = PlaneScaffold(metric_scale=False)
    frames, solved, segments = _inputs(capture, scaffold)
    warped = refine_with_warps([f.view for f in frames], solved, scaffold.global_alignment, WarpAlignmentConfig(), None,
                               segments, fix_reference)
    before = _log_errors(capture, frames, lambda k, f: solved.scale[k] * f.prior + solved.shift[k])
    after = _log_errors(capture, frames, lambda k, f: warped.depth(k, f.prior, f.rays[:, :2]))
    spread = lambda logs: np.mean([np.median(np.abs(v - np.median(v))) for v in logs])  # noqa: E731
    bias = lambda logs: np.sqrt(np.mean([np.median(v) ** 2 for v in logs]))  # noqa: E731
    assert spread(after) < 0.3 * spread(before) and spread(after) < 0.003
    assert bias(after) < 0.01
    if fix_reference:
        assert np.abs(warped.nodes[0]).max() == 0.0 and warped.scale[0] == solved.scale[0]


def test_drifting_centres_are_partly_recovered(tmp_path):
    # Exact priors, device centres off the true ones by a random walk of 1 cm per frame (RMS,
    # 2.5 cm over the sweep). Measured at this seed: the corrections remove a quarter of the
    # centre error and the median depth error drops from 0.31 % to 0.16 %.
    rng = np.random.default_rng(3)
    offsets = np.concatenate([np.zeros((1, 3)), np.cumsum(0.0058 * rng.standard_normal((23, 3)), axis=0)])
    capture = write_room(tmp_path, device_offsets_m=offsets)
    scaffold = PlaneScaffold(planar_shift=EXACT_PRIOR_SHIFTS)
    frames, solved, segments = _inputs(capture, scaffold)
    views = [f.view for f in frames]
    errors = {}
    for correct in (True, False):
        warped = refine_with_warps(views, solved, scaffold.global_alignment,
                                   WarpAlignmentConfig(correct_centres=correct), None, segments)
        logs = _log_errors(capture, frames, lambda k, f: warped.depth(k, f.prior, f.rays[:, :2]))  # noqa: B023
        errors[correct] = np.median([np.median(np.abs(v)) for v in logs])
        if correct:
            needed = -(offsets - offsets[0])  # device = true + offset; frame 0 is the reference
            residual = np.sqrt(((needed - warped.centre_correction_m) ** 2).sum(1).mean())
            assert residual < 0.8 * np.sqrt((needed**2).sum(1).mean())
            corrected = warped.viewmat(5, views[5].viewmat)
            centre = -corrected[:3, :3].T @ corrected[:3, 3]
            device = -views[5].viewmat[:3, :3].T @ views[5].viewmat[:3, 3]
            np.testing.assert_allclose(centre - device, warped.centre_correction_m[5], atol=1e-12)
    assert errors[True] < 0.6 * errors[False]


def test_frames_with_their_own_intrinsics_use_their_own_grids():
    from lhgs.init.scaffold.warp.field import WarpGrid
    from lhgs.init.scaffold.warp.pairs import bilinear_per_frame

    wide = WarpGrid.of_image(np.array([[50.0, 0, 40], [0, 50.0, 30], [0, 0, 1]]), 60, 80, 4, 3)
    narrow = WarpGrid.of_image(np.array([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]]), 60, 80, 4, 3)
    xy = np.random.default_rng(2).uniform(-0.4, 0.4, size=(200, 2))
    frames = np.arange(200) % 2
    index, weight = bilinear_per_frame([wide, narrow], frames, xy)
    for f, grid in enumerate((wide, narrow)):
        expect = grid.bilinear(xy[frames == f])
        np.testing.assert_array_equal(index[frames == f], expect[0])
        np.testing.assert_array_equal(weight[frames == f], expect[1])


@pytest.mark.parametrize("yaws", [[0.0], [0.0, 3.0]])
def test_frames_without_pairs_are_left_as_they_are(tmp_path, yaws):
    # One frame, or two looking opposite ways: no pair sample; the priors alone keep every
    # frame at its start (warp 0, no correction), and the scaffold runs through.
    capture = write_room(tmp_path, n_frames=len(yaws), yaws_rad=np.array(yaws))
    scaffold = PlaneScaffold()
    frames, solved, segments = _inputs(capture, scaffold)
    warped = refine_with_warps([f.view for f in frames], solved, scaffold.global_alignment, WarpAlignmentConfig(), None,
                               segments)
    assert np.abs(warped.nodes).max() < 1e-6 and np.abs(warped.centre_correction_m).max() < 1e-6
    # frame 0's scale is free under the frames' gauge, held by the mean depth to its start
    assert warped.scale[0] == pytest.approx(solved.scale[0], rel=1e-4)
    assert len(scaffold.run(capture).points) > 0


def test_a_planar_shift_its_pairs_contradict_is_released(tmp_path):
    # Exact priors; frame 7's planar shift estimate is off by 30 % of its median prior (what a
    # prior's wave does to some frames). Its pairs want it back: released, it returns to within
    # 4 % (measured 2.5 %) and its depth error drops by over half; held, it stays where it was.
    capture = write_room(tmp_path)
    scaffold = PlaneScaffold(metric_scale=False)
    frames = [scaffold._prepare(capture, i, True, _ScaffoldStats()) for i in capture.train_indices]
    median = np.median(frames[7].prior[frames[7].positive])
    frames[7].view.planar_shift = 0.3 * median  # the exact prior's shift is 0
    solved = scaffold._align([f.view for f in frames], _ScaffoldStats(), capture.prior_depth_metric)
    segments = [s for k, f in enumerate(frames)
                for s in scaffold._plane_samples(k, f, solved.scale[k], solved.shift[k])]
    worst = {}
    for tolerance in (0.08, np.inf):
        warped = refine_with_warps([f.view for f in frames], solved, scaffold.global_alignment,
                                   WarpAlignmentConfig(shift_release_rel=tolerance), None, segments)
        logs = _log_errors(capture, frames, lambda k, f: warped.depth(k, f.prior, f.rays[:, :2]))  # noqa: B023
        worst[tolerance] = np.abs(logs[7]).max()
        if np.isfinite(tolerance):
            assert abs(warped.shift[7]) < 0.04 * median
            assert np.all(np.abs(warped.shift[np.arange(len(frames)) != 7]) < 0.01 * median)  # the others held
        else:
            assert warped.shift[7] == pytest.approx(0.3 * median, rel=1e-3)
    assert worst[0.08] < 0.5 * worst[np.inf]
