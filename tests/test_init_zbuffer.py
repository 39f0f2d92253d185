"""The compiled z-buffer of ``project_points``: the same points and depths, bit for bit, as the
plain array arithmetic it replaced, on a random cloud with points behind the camera, outside the
image and occluded."""

from __future__ import annotations

import numpy as np

from lhgs.init.zbuffer import project_points

H, W = 30, 40
K = np.array([[32.0, 0.0, 20.0], [0.0, 32.0, 15.0], [0.0, 0.0, 1.0]])


def _reference(points, normals, viewmat, tolerance):
    """The numpy arithmetic ``project_points`` computed before it was compiled."""
    depth = np.full(H * W, np.inf)
    rot, trans = viewmat[:3, :3], viewmat[:3, 3]
    cam = points @ rot.T + trans
    front = cam[:, 2] > 1e-9
    cam, normals = cam[front], normals[front] @ rot.T
    uv = np.stack([K[0, 0] * cam[:, 0] / cam[:, 2] + K[0, 2], K[1, 1] * cam[:, 1] / cam[:, 2] + K[1, 2]], axis=1)
    cols, rows = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
    inside = (cols >= 0) & (cols < W) & (rows >= 0) & (rows < H)
    pixel = rows[inside] * W + cols[inside]
    cam, normals, uv = cam[inside], normals[inside], uv[inside]
    np.minimum.at(depth, pixel, cam[:, 2])
    visible = cam[:, 2] <= depth[pixel] * (1.0 + tolerance)
    return depth.reshape(H, W), pixel[visible], uv[visible], cam[visible], normals[visible]


def test_projection_matches_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(5)
    points = rng.normal(0.0, 1.5, (20_000, 3))  # about half behind the camera, many outside
    normals = rng.normal(size=points.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[::7] = np.nan  # points without a plane
    angle = 0.3
    viewmat = np.eye(4)
    viewmat[:3, :3] = [[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]]
    viewmat[:3, 3] = [0.1, -0.2, 0.3]
    proj = project_points(points, normals, viewmat, K, H, W, 0.05)
    depth, pixel, uv, cam, normals_cam = _reference(points, normals, viewmat, 0.05)
    assert 0 < len(pixel) < len(points) // 2
    np.testing.assert_array_equal(proj.depth, depth)
    np.testing.assert_array_equal(proj.pixel, pixel)
    np.testing.assert_array_equal(proj.uv, uv)
    np.testing.assert_array_equal(proj.cam, cam)
    np.testing.assert_array_equal(proj.normals, normals_cam)


def test_empty_cloud_projects_to_an_empty_depth_map():
    proj = project_points(np.zeros((0, 3)), np.zeros((0, 3)), np.eye(4), K, H, W, 0.05)
    assert np.isinf(proj.depth).all() and proj.pixel.size == 0 and proj.cam.shape == (0, 3) and proj.normals.shape == (0, 3)
