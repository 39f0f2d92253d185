"""The compiled prior-normal conversion against the numpy arithmetic it replaced, bit for bit, and
its known answers: unit length, OpenCV axes, facing the camera."""

from __future__ import annotations

import numpy as np

from lhgs.geometry.convention import backproject_zdepth, normals_gl_to_cv
from lhgs.init.scaffold.prior_normals import facing_unit_normals

K = np.array([[50.0, 0.0, 40.0], [0.0, 50.0, 30.0], [0.0, 0.0, 1.0]])


def _reference(normals_gl, rays):
    normals = normals_gl_to_cv(normals_gl.astype(np.float64))
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    normals[(normals * rays).sum(1) > 0] *= -1.0
    return normals


def test_matches_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(3)
    rays = backproject_zdepth(np.ones((60, 80)), K).reshape(-1, 3)
    normals_gl = (rng.normal(size=rays.shape) * rng.uniform(0.5, 2.0, (len(rays), 1))).astype(np.float32)
    normals_gl[::97] = 0.0  # a zero vector: the norm floor keeps it finite
    np.testing.assert_array_equal(facing_unit_normals(normals_gl, rays), _reference(normals_gl, rays))


def test_known_answers():
    rays = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]])
    # OpenGL +z points back at the camera, OpenCV -z; a normal pointing away is flipped.
    normals_gl = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, -3.0]], np.float32)
    np.testing.assert_allclose(facing_unit_normals(normals_gl, rays), [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
