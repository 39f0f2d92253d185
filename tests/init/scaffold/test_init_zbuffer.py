"""The compiled z-buffer of ``project_points`` and the prior pairing of ``pair_with_prior``: the same
points, depths and pairs, bit for bit, as the plain array arithmetic they replaced, on random
clouds with points behind the camera, outside the image, occluded, off planes and at grazing
angles."""

from __future__ import annotations

import numpy as np

from lhgs.init.scaffold.zbuffer import Projection, pair_with_prior, project_points, sample_bilinear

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
    assert (np.isinf(proj.depth).all() and proj.pixel.size == 0 and proj.cam.shape == (0, 3)
            and proj.normals.shape == (0, 3))


def _reference_pairs(proj, prior, positive, prior_normals, min_cos, min_normal_cos):
    """The numpy arithmetic of the prior pairing before it was compiled."""
    rows, cols = np.divmod(proj.pixel, W)
    rays = np.stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(cols))], axis=1)
    n_dot_r = (proj.normals * rays).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = (proj.normals * proj.cam).sum(1) / n_dot_r
        stable = np.abs(n_dot_r) / np.linalg.norm(rays, axis=1) > min_cos
    centre = np.where(stable & (centre > 0), centre, np.nan)
    on_plane = np.isfinite(centre)
    interpolated, ok = sample_bilinear(prior, positive, proj.uv)
    flat_prior, flat_positive = prior.ravel(), positive.ravel()
    paired = np.where(on_plane, flat_prior[proj.pixel], interpolated)
    ok = np.where(on_plane, flat_positive[proj.pixel], ok)
    cos = (proj.normals * prior_normals[proj.pixel]).sum(1)
    ok &= ~(on_plane & (cos < min_normal_cos))
    depth = np.where(on_plane, centre, proj.cam[:, 2])
    return proj.pixel[ok], paired[ok], depth[ok]


def test_prior_pairs_match_the_array_arithmetic_bit_for_bit():
    rng = np.random.default_rng(6)
    m = 20_000
    pixel = rng.integers(0, H * W, m)
    uv = np.stack([pixel % W + rng.random(m), pixel // W + rng.random(m)], axis=1)
    cam = np.c_[rng.normal(0.0, 1.0, (m, 2)), rng.uniform(0.5, 4.0, m)]
    normals = rng.normal(size=(m, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[::5] = np.nan  # points without a plane
    normals[1::50] = [1.0, 0.0, 0.0]  # grazing or parallel to some centre rays
    proj = Projection(np.zeros((H, W)), pixel, uv, cam, normals)
    prior = rng.uniform(0.5, 4.0, (H, W))
    positive = rng.random((H, W)) > 0.1
    prior_normals = rng.normal(size=(H * W, 3))
    prior_normals /= np.linalg.norm(prior_normals, axis=1, keepdims=True)
    found = pair_with_prior(proj, K, prior, positive, prior_normals, 0.05, 0.3)
    expected = _reference_pairs(proj, prior, positive, prior_normals, 0.05, 0.3)
    assert 0 < len(expected[0]) < m
    for got, want in zip(found, expected):
        np.testing.assert_array_equal(got, want)
    unchecked = pair_with_prior(proj, K, prior, positive, None, 0.05, 0.3)
    assert np.array_equal(unchecked[2], _reference_pairs(proj, prior, positive, prior_normals, 0.05, -2.0)[2],
                          equal_nan=True)
