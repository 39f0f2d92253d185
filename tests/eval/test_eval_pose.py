"""Pose errors after gauge removal: a similarity of the true poses scores 0 and its scale
is recovered; a 2 degree rotation of one frame reads 2 degrees; pure-rotation sweeps fall
back to rotation alignment."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lhgs.eval.metrics.pose_metrics import pose_errors, umeyama


def _viewmats(rot_c2w: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Camera-to-world rotations [F, 3, 3] and centres [F, 3] -> world-to-camera [F, 4, 4]."""
    out = np.zeros((len(centres), 4, 4))
    out[:, :3, :3] = np.swapaxes(rot_c2w, 1, 2)
    out[:, :3, 3] = -(out[:, :3, :3] @ centres[..., None])[..., 0]
    out[:, 3, 3] = 1.0
    return out


def _random_rig(frames: int, seed: int, radius_m: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    rots = Rotation.random(frames, random_state=seed).as_matrix()
    return rots, radius_m * rng.standard_normal((frames, 3))


def _similar(rots, centres, s, rot_w, t_w):
    """The same rig seen in a world moved by x -> s rot_w x + t_w."""
    return rot_w @ rots, s * centres @ rot_w.T + t_w


def test_similarity_of_truth_scores_zero_and_recovers_scale():
    rots, centres = _random_rig(20, seed=0)
    gt = _viewmats(rots, centres)
    rot_w = Rotation.from_euler("xyz", [30, -50, 110], degrees=True).as_matrix()
    est = _viewmats(*_similar(rots, centres, 2.5, rot_w, np.array([1.0, -2.0, 0.5])))
    for gauge, name in (("orient", "orient"), ("centres", "sim3")):
        out = pose_errors(est, gt, gauge=gauge)
        assert out["gauge"] == name
        assert out["scale"] == pytest.approx(1 / 2.5, rel=1e-10)
        assert max(out["rot_deg"]) < 1e-6 and max(out["trans_cm"]) < 1e-8
    # Without scale the wrong size remains: centres are off by (1 - 1/2.5) of their spread.
    rigid = pose_errors(est, gt, with_scale=False, gauge="centres")
    assert rigid["gauge"] == "se3" and rigid["scale"] == 1.0
    assert max(rigid["rot_deg"]) < 1e-6 and rigid["trans_cm_mean"] > 5.0
    est_rigid = _viewmats(*_similar(rots, centres, 1.0, rot_w, np.array([0.3, 0.0, -1.0])))
    assert max(pose_errors(est_rigid, gt, with_scale=False)["trans_cm"]) < 1e-8


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(1)
    src = rng.standard_normal((10, 3))
    rot = Rotation.from_rotvec([0.3, -1.2, 0.7]).as_matrix()
    dst = 0.7 * src @ rot.T + np.array([0.1, 0.2, 0.3])
    s, r, t = umeyama(src, dst)
    assert s == pytest.approx(0.7, rel=1e-12)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(t, [0.1, 0.2, 0.3], atol=1e-12)


def test_two_degree_rotation_of_one_frame():
    rots, centres = _random_rig(40, seed=2)
    gt = _viewmats(rots, centres)
    bumped = rots.copy()
    bumped[7] = Rotation.from_rotvec(np.radians(2.0) * np.array([0.6, 0.0, 0.8])).as_matrix() @ rots[7]
    out = pose_errors(_viewmats(bumped, centres), gt, gauge="centres")
    # The centres did not move, so the centre alignment is exact and the error is exactly 2.
    assert out["rot_deg"][7] == pytest.approx(2.0, abs=1e-9)
    assert max(np.delete(out["rot_deg"], 7)) < 1e-9
    assert out["rot_deg_median"] < 1e-9 and out["rot_deg_mean"] == pytest.approx(2.0 / 40)


def test_moved_centre_of_one_frame():
    frames = 50
    rots, centres = _random_rig(frames, seed=3)
    moved = centres.copy()
    moved[4] += np.array([0.0, 0.05, 0.0])  # 5 cm
    out = pose_errors(_viewmats(rots, moved), _viewmats(rots, centres))
    # The alignment spreads a little of the 5 cm over all frames (the centroid alone takes 1/F).
    assert out["trans_cm"][4] == pytest.approx(5.0 * (1 - 1 / frames), abs=0.2)
    assert out["trans_cm_median"] < 0.3


def test_pure_rotation_falls_back_to_rotation_alignment():
    frames = 60
    rots = Rotation.random(frames, random_state=4).as_matrix()
    centre = np.array([[0.2, 1.5, -0.3]])
    gt = _viewmats(rots, np.repeat(centre, frames, 0))
    rot_w = Rotation.from_rotvec([0.0, 0.0, 1.0]).as_matrix()
    est_rots, est_centres = _similar(rots, np.repeat(centre, frames, 0), 1.0, rot_w, np.array([0.5, 0.0, 0.0]))
    out = pose_errors(_viewmats(est_rots, est_centres), gt)
    assert out["gauge"] == "rotation" and out["scale"] == 1.0
    assert max(out["rot_deg"]) < 1e-6 and max(out["trans_cm"]) < 1e-8
    # One frame rotated by 2 degrees: the mean absorbs about 1/F of it.
    est_rots[9] = Rotation.from_rotvec([np.radians(2.0), 0.0, 0.0]).as_matrix() @ est_rots[9]
    out = pose_errors(_viewmats(est_rots, est_centres), gt)
    assert out["rot_deg"][9] == pytest.approx(2.0 * (1 - 1 / frames), abs=0.02)
    assert out["rot_deg_median"] == pytest.approx(2.0 / frames, abs=0.01)


def test_two_frames_and_collinear_centres_fall_back():
    rots, centres = _random_rig(6, seed=5)
    gt = _viewmats(rots, centres)
    assert pose_errors(gt[:2], gt[:2])["gauge"] == "rotation"
    line = np.outer(np.linspace(0.0, 1.0, 6), [1.0, 2.0, 0.5])
    out = pose_errors(_viewmats(rots, line), _viewmats(rots, line))
    assert out["gauge"] == "rotation" and max(out["trans_cm"]) < 1e-8


def test_orientation_gauge_is_not_tilted_by_centre_drift_on_a_small_circle():
    """A lighthouse rig: 40 cameras on a 25 cm circle facing outward, the estimate's centres
    drifted by a random walk of a few cm and its orientations exact. The centre (Umeyama) gauge tilts by about
    drift / radius and charges degrees to every frame; the orientation gauge charges nothing."""
    yaw = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    rots = Rotation.from_euler("y", yaw[:, None]).as_matrix()
    centres = 0.25 * np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=1)
    drift = np.cumsum(np.random.default_rng(3).standard_normal((40, 3)) * 0.004, axis=0)  # a random walk
    gt, est = _viewmats(rots, centres), _viewmats(rots, centres + drift)
    assert pose_errors(est, gt, gauge="orient")["rot_deg_mean"] < 1e-6
    assert pose_errors(est, gt, gauge="centres")["rot_deg_mean"] > 1.0
