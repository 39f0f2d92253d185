"""The simulated phone: lighthouse sweep, ARKit-like drift, timestamps and auto-exposure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lhgs.data import Capture
from lhgs.geometry.convention import c2w_gl_to_viewmat
from lhgs.synth import SCENES, SweepConfig, SynthConfig, generate, render_view
from lhgs.synth.config import DriftConfig
from lhgs.synth.phone.drift import apply_drift, drift_increments, drift_walk
from lhgs.synth.phone.sweep import frame_interval_s, sweep_poses
from lhgs.synth.srgb import srgb_to_linear

SIZE = dict(width=80, height=60, frames=16)


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Capture:
    return Capture.load(generate("bedroom", tmp_path_factory.mktemp("cam"), SynthConfig(**SIZE)))


def test_sweep_circles_the_centre_looking_outward():
    centre = np.array([2.0, 1.5, 2.0])
    cfg = SweepConfig(height_jitter_m=0.0)
    poses = sweep_poses(tuple(centre), 0.3, 24, cfg, np.random.default_rng(0))
    offset = poses[:, :3, 3] - centre
    np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), 0.3, atol=1e-12)
    np.testing.assert_allclose(offset[:, 1], 0.0, atol=1e-12)
    forward = -poses[:, :3, 2]
    horizontal = forward[:, [0, 2]] / np.linalg.norm(forward[:, [0, 2]], axis=-1, keepdims=True)
    radial = offset[:, [0, 2]] / 0.3
    np.testing.assert_allclose(horizontal, radial, atol=1e-12)
    # Pitch jitter only: the camera's x axis stays horizontal (no roll).
    np.testing.assert_allclose(poses[:, 1, 0], 0.0, atol=1e-12)
    pitch = np.degrees(np.arcsin(forward[:, 1]))
    assert 1.0 < np.std(pitch) < 3.5  # configured std: 2 degrees
    yaw = np.degrees(np.arctan2(radial[:, 0], -radial[:, 1]))
    np.testing.assert_allclose(np.diff(np.unwrap(np.radians(yaw))), math.radians(15.0), atol=1e-12)


def test_partial_sweep_ends_at_its_angle():
    poses = sweep_poses((0, 1.5, 0), 0.2, 10, SweepConfig(sweep_deg=90.0), np.random.default_rng(0))
    first, last = poses[0, :3, 3], poses[-1, :3, 3]
    cos = np.dot(first[[0, 2]], last[[0, 2]]) / 0.2**2
    assert math.degrees(math.acos(cos)) == pytest.approx(90.0)
    assert frame_interval_s(SweepConfig(sweep_deg=90.0), 10) == pytest.approx(10.0 / 15.0)


def test_drift_walk_increments_match_configured_rates():
    cfg = DriftConfig(translation_m_per_s=0.02, rotation_deg_per_s=0.2)
    dt = 0.5
    R, t = drift_walk(4001, dt, cfg, np.random.default_rng(1))
    np.testing.assert_array_equal(R[0], np.eye(3))
    np.testing.assert_array_equal(t[0], 0.0)
    true = np.tile(np.eye(4), (4001, 1, 1))
    angles, steps = drift_increments(true, apply_drift(true, R, t))
    assert np.sqrt(np.mean(steps**2)) == pytest.approx(0.02 * dt, rel=0.03)
    assert np.sqrt(np.mean(angles**2)) == pytest.approx(math.radians(0.2) * dt, rel=0.03)


def test_capture_drift_and_timestamps(capture):
    cfg = capture.scene_info["config"]
    dt = capture.scene_info["frame_interval_s"]
    assert dt == pytest.approx(360.0 / 16 / cfg["sweep"]["yaw_rate_deg_per_s"])
    np.testing.assert_allclose([f.timestamp for f in capture.frames], dt * np.arange(len(capture)))
    true = np.stack([f.gt_c2w_gl for f in capture.frames])
    device = np.stack([f.c2w_gl for f in capture.frames])
    np.testing.assert_allclose(device[0], true[0], atol=1e-12)
    assert not np.allclose(device[-1], true[-1], atol=1e-3), "test and train views all drift"
    angles, steps = drift_increments(true, device)
    # 15 steps: the RMS estimate has a relative standard error of about 1 / sqrt(90).
    assert np.sqrt(np.mean(steps**2)) == pytest.approx(cfg["drift"]["translation_m_per_s"] * dt, rel=0.35)
    assert np.sqrt(np.mean(angles**2)) == pytest.approx(math.radians(cfg["drift"]["rotation_deg_per_s"]) * dt, rel=0.35)


def test_ideal_capture_has_no_drift_and_unit_exposure(tmp_path):
    cap = Capture.load(generate("bedroom", tmp_path, SynthConfig.ideal(width=40, height=30, frames=4)))
    for f in cap.frames:
        np.testing.assert_array_equal(f.c2w_gl, f.gt_c2w_gl)
        assert f.exposure.gain == (1.0, 1.0, 1.0) and f.exposure.bias == (0.0, 0.0, 0.0)


def wall_pixels(view, scene, margin: int = 2) -> np.ndarray:
    """[H, W] pixels of painted walls, at least ``margin`` pixels from any other object."""
    wall = np.isin(view.object_id, [i for i, n in enumerate(scene.object_names()) if n.startswith("wall_")])
    inner = wall.copy()
    for dy in range(-margin, margin + 1):
        for dx in range(-margin, margin + 1):
            inner &= np.roll(wall, (dy, dx), axis=(0, 1))
    return inner


def test_recorded_gain_matches_the_image_against_the_ideal_render(capture):
    scene = SCENES["bedroom"]()
    gains = np.array([f.exposure.gain for f in capture.frames])
    assert np.ptp(gains[:, 1]) > 0.1, "auto-exposure must change the gain over a sweep"
    assert np.ptp(gains[:, 0] / gains[:, 1]) > 0.005, "white balance must drift"
    for i in (0, 5, 11):
        frame = capture.frames[i]
        view = render_view(scene, frame.gt_c2w_gl, frame.intrinsics)
        observed = srgb_to_linear(capture.image(i))
        # Unclipped, well above 8-bit quantisation steps.
        usable = wall_pixels(view, scene) & (observed.min(-1) > 0.05) & (observed.max(-1) < 0.9)
        assert usable.sum() > 100
        ratio = np.median(observed[usable] / view.radiance[usable], axis=0)
        np.testing.assert_allclose(ratio, frame.exposure.gain, rtol=0.01)


def test_gain_ratio_of_a_wall_patch_seen_in_two_frames(capture):
    """Lambertian walls look equally bright from both views: linear values at the same
    wall point differ only by the ratio of the two frames' gains."""
    scene = SCENES["bedroom"]()
    i, j = 4, 5
    fi, fj = capture.frames[i], capture.frames[j]
    expected = np.divide(fj.exposure.gain, fi.exposure.gain)
    assert abs(expected[1] - 1) > 0.1, "pick a pair across which the exposure changes"
    view_i = render_view(scene, fi.gt_c2w_gl, fi.intrinsics)
    K = fi.intrinsics.K()
    depth = capture.gt_depth(i)
    H, W = depth.shape
    v, u = np.nonzero(wall_pixels(view_i, scene))
    z = depth[v, u]
    p_cam = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0] * z, (v + 0.5 - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    to_j = c2w_gl_to_viewmat(fj.gt_c2w_gl) @ np.linalg.inv(c2w_gl_to_viewmat(fi.gt_c2w_gl))
    q = p_cam @ to_j[:3, :3].T + to_j[:3, 3]
    uj = np.floor(K[0, 0] * q[:, 0] / q[:, 2] + K[0, 2]).astype(int)
    vj = np.floor(K[1, 1] * q[:, 1] / q[:, 2] + K[1, 2]).astype(int)
    inside = (uj >= 0) & (uj < W) & (vj >= 0) & (vj < H)
    a = srgb_to_linear(capture.image(i))[v[inside], u[inside]]
    b = srgb_to_linear(capture.image(j))[vj[inside], uj[inside]]
    usable = (a.min(-1) > 0.05) & (b.min(-1) > 0.05) & (a.max(-1) < 0.9) & (b.max(-1) < 0.9)
    assert usable.sum() > 100
    ratio = np.median(b[usable] / a[usable], axis=0)
    np.testing.assert_allclose(ratio, expected, rtol=0.015)
