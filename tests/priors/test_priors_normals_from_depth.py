"""Normals from depth by local plane fits: exact on an analytic plane, within 2 degrees (median)
of the true normals on a built-in room's surfaces, no value across a depth edge or a hole."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.data.capture import Capture
from lhgs.priors.normals_from_depth import normals_from_depth
from lhgs.synth import generate

K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])


def plane_depth(normal_cv: np.ndarray, offset: float, w: int = 80, h: int = 60) -> np.ndarray:
    """Z-depth of the plane n . X = offset (OpenCV camera frame) along each pixel's ray."""
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    return offset / (rays @ normal_cv)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


def test_an_analytic_plane_gets_its_normal_facing_the_camera():
    n_cv = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])  # faces the camera
    depth = plane_depth(-n_cv, 2.0)
    got = normals_from_depth(depth, K)
    inside = np.linalg.norm(got, axis=-1) > 0
    assert inside[5:-5, 5:-5].all()
    want_gl = n_cv * np.array([1.0, -1.0, -1.0])
    assert angles_deg(got[inside], want_gl).max() < 0.05
    # Known only up to scale: the same normals.
    np.testing.assert_allclose(normals_from_depth(3.7 * depth, K), got, atol=1e-5)


def test_a_depth_edge_and_a_hole_get_no_normal():
    depth = np.full((60, 80), 2.0)
    depth[:, 40:] = 4.0  # a step
    depth[10:20, 10:20] = 0.0  # no value
    got = np.linalg.norm(normals_from_depth(depth, K), axis=-1)
    assert (got[:, 37:43] == 0).all() and (got[10:20, 10:20] == 0).all()
    assert (got[30, 5:35] > 0.99).all() and (got[30, 46:75] > 0.99).all()
    with pytest.raises(ValueError, match="odd"):
        normals_from_depth(depth, K, window=4)


def test_a_built_in_room_within_two_degrees_on_its_surfaces(tmp_path):
    capture = Capture.load(generate("playroom", tmp_path))
    errors = []
    for i in range(0, len(capture.frames), 8):
        got = normals_from_depth(capture.gt_depth(i), capture.frames[i].intrinsics.K())
        true = capture.gt_normal(i)
        both = (np.linalg.norm(got, axis=-1) > 0) & (np.linalg.norm(true, axis=-1) > 0)
        assert both.mean() > 0.5  # most of the image gets a normal
        errors.append(angles_deg(got[both], true[both]))
    assert np.median(np.concatenate(errors)) < 2.0
