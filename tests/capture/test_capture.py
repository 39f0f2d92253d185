"""Capture reading and writing: round trip, lazy access, conventions, split rule."""

import json

import numpy as np
import pytest

from lhgs.data import Capture
from lhgs.geometry.convention import c2w_gl_to_viewmat, invert_rigid, normals_gl_to_cv, viewmat_to_c2w_gl
from tests.fixtures.capture_factory import H, W, make_capture, yaw_c2w


def test_round_trip_preserves_everything(tmp_path):
    make_capture(tmp_path, n_frames=9)
    cap = Capture.load(tmp_path)
    assert len(cap) == 9
    assert cap.test_indices == [0, 8]  # no split key: every 8th frame is a test view
    assert cap.has("prior_depth_file_path") and cap.has_gt_poses
    np.testing.assert_allclose(cap.frames[3].c2w_gl, yaw_c2w(2 * np.pi * 3 / 9))
    img = cap.image(2)
    assert img.shape == (H, W, 3) and img.dtype == np.float32 and 0 <= img.min() and img.max() <= 1
    prior, depth = cap.prior_depth(1), cap.gt_depth(1)
    np.testing.assert_allclose(prior, 0.5 * depth + 0.1, rtol=1e-6)
    assert cap.frames[4].exposure.gain == (1.0, 1.0, 1.0)
    assert cap.frames[5].timestamp == pytest.approx(5 / 30.0)


def test_explicit_split_wins_over_the_rule(tmp_path):
    make_capture(tmp_path, n_frames=9, explicit_split=True)
    meta = json.loads((tmp_path / "transforms.json").read_text())
    meta["frames"][3]["split"] = "test"
    (tmp_path / "transforms.json").write_text(json.dumps(meta))
    assert Capture.load(tmp_path).test_indices == [0, 3, 8]


def test_loading_reads_no_image(tmp_path, monkeypatch):
    make_capture(tmp_path)
    import cv2

    calls = []
    monkeypatch.setattr(cv2, "imread", lambda *a, **k: calls.append(a))
    Capture.load(tmp_path)
    assert calls == []


def test_writer_is_deterministic(tmp_path):
    a, b = make_capture(tmp_path / "a"), make_capture(tmp_path / "b")
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_viewmat_maps_world_points_to_opencv_camera():
    c2w = yaw_c2w(0.3)
    viewmat = c2w_gl_to_viewmat(c2w)
    # A point 2 m in front of an OpenGL camera (at -z) is at +z = 2 in OpenCV camera axes.
    p_world = c2w @ np.array([0.1, 0.2, -2.0, 1.0])
    p_cam = viewmat @ p_world
    np.testing.assert_allclose(p_cam[:3], [0.1, -0.2, 2.0], atol=1e-12)
    np.testing.assert_allclose(viewmat_to_c2w_gl(viewmat), c2w, atol=1e-12)
    np.testing.assert_allclose(invert_rigid(viewmat) @ viewmat, np.eye(4), atol=1e-12)
    n = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(normals_gl_to_cv(normals_gl_to_cv(n)), n)


def test_a_capture_without_test_views_has_an_empty_test_pose_stack(tmp_path):
    make_capture(tmp_path, explicit_split=True)
    edit = json.loads((tmp_path / "transforms.json").read_text())
    for frame in edit["frames"]:
        frame["split"] = "train"
    (tmp_path / "transforms.json").write_text(json.dumps(edit))
    cap = Capture.load(tmp_path)
    assert cap.test_indices == [] and cap.viewmats(cap.test_indices).shape == (0, 4, 4)
