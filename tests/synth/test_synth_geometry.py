"""Ground-truth geometry of every built-in scene: depth agrees across views under the true
poses, and normals agree with the depth they come with."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.data import Capture
from lhgs.geometry.convention import backproject_zdepth, c2w_gl_to_viewmat, invert_rigid, normals_gl_to_cv
from lhgs.synth import SCENES, SynthConfig, generate

CFG = SynthConfig(width=80, height=60, frames=24)


@pytest.fixture(scope="module", params=list(SCENES))
def capture(request, tmp_path_factory) -> Capture:
    return Capture.load(generate(request.param, tmp_path_factory.mktemp("geom"), CFG))


def world_points(cap: Capture, i: int) -> np.ndarray:
    """[H, W, 3] world points of frame i's true depth."""
    K = cap.frames[i].intrinsics.K()
    p_cam = backproject_zdepth(cap.gt_depth(i), K)
    c2w_cv = invert_rigid(c2w_gl_to_viewmat(cap.frames[i].gt_c2w_gl))
    return p_cam @ c2w_cv[:3, :3].T + c2w_cv[:3, 3]


def reprojection_errors(cap: Capture, i: int, j: int) -> np.ndarray:
    """Relative z-depth errors of frame i's points seen from frame j, on co-visible pixels
    whose bilinear lookup in j does not straddle a depth edge."""
    K = cap.frames[j].intrinsics.K()
    view = c2w_gl_to_viewmat(cap.frames[j].gt_c2w_gl)
    p = world_points(cap, i).reshape(-1, 3) @ view[:3, :3].T + view[:3, 3]
    z = p[:, 2]
    front = z > 0.05
    u = K[0, 0] * p[front, 0] / z[front] + K[0, 2] - 0.5
    v = K[1, 1] * p[front, 1] / z[front] + K[1, 2] - 0.5
    depth_j = cap.gt_depth(j)
    H, W = depth_j.shape
    inside = (u >= 0) & (v >= 0) & (u < W - 1) & (v < H - 1)
    u, v, z = u[inside], v[inside], z[front][inside]
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    corners = np.stack([depth_j[v0, u0], depth_j[v0, u0 + 1], depth_j[v0 + 1, u0], depth_j[v0 + 1, u0 + 1]])
    smooth = corners.max(0) < 1.02 * corners.min(0)
    sampled = (1 - fv) * ((1 - fu) * corners[0] + fu * corners[1]) + fv * ((1 - fu) * corners[2] + fu * corners[3])
    return (np.abs(z - sampled) / sampled)[smooth]


def test_depth_reprojects_into_neighbour_frames(capture):
    for i in range(len(capture) - 1):
        err = reprojection_errors(capture, i, i + 1)
        assert err.size > 0.2 * capture.gt_depth(i).size, f"frame {i}: too few co-visible pixels"
        # Occluded pixels are in `err` too; they are far fewer than half, so the median is geometric.
        assert np.median(err) < 0.005, f"frame {i}: median relative error {np.median(err):.4f}"


def normals_from_depth(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """[H, W] z-depth -> [H, W, 3] camera-frame OpenGL normals by central differences
    (border pixels are NaN), oriented towards the camera."""
    P = backproject_zdepth(depth, K)
    n = np.full(P.shape, np.nan)
    du = P[1:-1, 2:] - P[1:-1, :-2]
    dv = P[2:, 1:-1] - P[:-2, 1:-1]
    c = np.cross(dv, du)
    c /= np.linalg.norm(c, axis=-1, keepdims=True)
    c *= -np.sign(np.sum(c * P[1:-1, 1:-1], axis=-1, keepdims=True))
    n[1:-1, 1:-1] = c
    return normals_gl_to_cv(n)


def flat_interior(normal: np.ndarray, depth: np.ndarray, crease_deg: float = 10.0) -> np.ndarray:
    """[H, W] pixels whose 4-neighbours lie on the same smooth surface: no crease in the
    normals, and depth without a step (small second difference: a picture 2 cm proud of
    its wall is a step of under 1 %, which a first-difference test would miss)."""
    ok = np.zeros(depth.shape, dtype=bool)
    c_n, c_z = normal[1:-1, 1:-1], depth[1:-1, 1:-1]
    inner = np.ones(c_z.shape, dtype=bool)
    cos_crease = np.cos(np.radians(crease_deg))
    H, W = depth.shape
    for dy, dx in ((0, 1), (1, 0)):
        ahead = (slice(1 + dy, H - 1 + dy), slice(1 + dx, W - 1 + dx))
        behind = (slice(1 - dy, H - 1 - dy), slice(1 - dx, W - 1 - dx))
        for nb in (ahead, behind):
            inner &= np.sum(c_n * normal[nb], axis=-1) > cos_crease
        inner &= np.abs(depth[ahead] + depth[behind] - 2 * c_z) < 0.002 * c_z
    ok[1:-1, 1:-1] = inner
    return ok


def test_normals_face_the_camera_and_match_depth(capture):
    for i in range(0, len(capture), 3):
        normal, depth = capture.gt_normal(i), capture.gt_depth(i)
        K = capture.frames[i].intrinsics.K()
        np.testing.assert_allclose(np.linalg.norm(normal, axis=-1), 1.0, atol=1e-5)
        # In OpenGL camera coordinates a visible point is p = (x, y, -z); facing means n . p < 0.
        points_gl = normals_gl_to_cv(backproject_zdepth(depth, K))
        assert (np.sum(normal * points_gl, axis=-1) < 0).all(), f"frame {i}: a normal faces away"
        mask = flat_interior(normal, depth)
        assert mask.mean() > 0.5
        fd = normals_from_depth(depth, K)
        angle = np.degrees(np.arccos(np.clip(np.sum(fd[mask] * normal[mask], axis=-1), -1, 1)))
        assert np.median(angle) < 0.5, f"frame {i}: median {np.median(angle):.2f} deg"
        assert np.percentile(angle, 99) < 5.0, f"frame {i}: 99th percentile {np.percentile(angle, 99):.2f} deg"
