"""Spherical SfM: the sphere camera model, its solvers, and the whole initialization."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lhgs.data.capture import Capture
from lhgs.errors import InitError
from lhgs.geometry.convention import c2w_gl_to_viewmat
from lhgs.init.sfm import relative_rotation
from lhgs.init.sfm.sphere_bundle import Observations, bundle_adjust, reprojection_px
from lhgs.init.sfm.sphere_camera import fit_sphere, sphere_viewmats
from lhgs.init.sfm.sphere_reconstruction import SphereSolverConfig, reconstruct
from lhgs.init.sfm.spherical_sfm import SphericalSfmInit
from lhgs.init.sfm.tracks import build_tracks
from lhgs.registry import get
from tests.fixtures.sfm_box_room import (
    HALF_EXTENTS_M,
    MOTION_CENTRE_M,
    distance_to_walls_m,
    sphere_c2w_gl,
    write_box_room,
)

N_FRAMES, RADIUS_M, FOCAL_PX, W, H = 24, 0.25, 140.0, 160, 120


def rotation_errors_deg(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    """[N] angle (degrees) between estimated and true rotations [N, 3, 3]."""
    return np.degrees(Rotation.from_matrix(est @ np.swapaxes(true, 1, 2)).magnitude())


def synthetic_correspondences(noise_px: float, seed: int = 0):
    """Wall points seen by sphere cameras: per-frame normalised keypoints, pair matches, true viewmats."""
    rng = np.random.default_rng(seed)
    viewmats = c2w_gl_to_viewmat(sphere_c2w_gl(N_FRAMES, RADIUS_M))
    pts = rng.uniform(-1.0, 1.0, (4000, 3)) * HALF_EXTENTS_M
    face = rng.integers(0, 3, len(pts))
    pts[np.arange(len(pts)), face] = np.sign(pts[np.arange(len(pts)), face]) * HALF_EXTENTS_M[face]
    xy, seen = {}, {}
    for i, V in enumerate(viewmats):
        cam = pts @ V[:3, :3].T + V[:3, 3]
        px = cam[:, :2] / cam[:, 2:] * FOCAL_PX + [W / 2, H / 2]
        ids = np.flatnonzero((cam[:, 2] > 0.1) & (px[:, 0] > 0) & (px[:, 0] < W) & (px[:, 1] > 0) & (px[:, 1] < H))
        seen[i] = ids
        xy[i] = (px[ids] + rng.normal(0.0, noise_px, (len(ids), 2)) - [W / 2, H / 2]) / FOCAL_PX
    matches = {}
    for i in range(N_FRAMES):
        for j in range(i + 1, N_FRAMES):
            _, a, b = np.intersect1d(seen[i], seen[j], return_indices=True)
            if len(a) >= 20:
                matches[(i, j)] = np.stack([a, b], axis=1)
    return xy, matches, viewmats


def test_fit_sphere_recovers_centre_and_radius():
    centre, radius, rms = fit_sphere(c2w_gl_to_viewmat(sphere_c2w_gl(12, RADIUS_M)))
    np.testing.assert_allclose(centre, MOTION_CENTRE_M, atol=1e-9)
    assert radius == pytest.approx(RADIUS_M, abs=1e-9) and rms < 1e-9


def test_sphere_viewmats_put_cameras_on_the_sphere_looking_outward():
    rotations = Rotation.random(10, random_state=1).as_matrix()
    V = sphere_viewmats(rotations, 0.3, np.array([1.0, 2.0, 3.0]))
    centres = -np.einsum("nji,nj->ni", V[:, :3, :3], V[:, :3, 3])
    axes = rotations[:, 2, :]  # optical axis in the world: R^T e_z
    np.testing.assert_allclose(centres, [1.0, 2.0, 3.0] + 0.3 * axes, atol=1e-12)


def test_relative_rotation_is_exact_without_noise_and_robust_to_outliers():
    xy, matches, V = synthetic_correspondences(noise_px=0.0)
    i, j = 3, 5
    m = matches[(i, j)].copy()
    true = V[j, :3, :3] @ V[i, :3, :3].T
    R, inliers = relative_rotation.estimate(xy[i][m[:, 0]], xy[j][m[:, 1]], FOCAL_PX, 2.0)
    assert rotation_errors_deg(R[None], true[None])[0] < 1e-3 and inliers.all()
    # A fifth of the matches shuffled: gross outliers.
    rng = np.random.default_rng(2)
    bad = rng.choice(len(m), len(m) // 5, replace=False)
    m[bad, 1] = rng.permutation(m[bad, 1])
    R, inliers = relative_rotation.estimate(xy[i][m[:, 0]], xy[j][m[:, 1]], FOCAL_PX, 2.0)
    assert rotation_errors_deg(R[None], true[None])[0] < 0.05
    assert inliers.sum() <= len(m) - 0.9 * len(bad)


def test_tracks_join_matches_and_drop_inconsistent_chains():
    # 0:0-1:0-2:0 is one track; 0:1-1:1-2:1-0:2 returns to frame 0 on another keypoint.
    matches = {(0, 1): np.array([[0, 0], [1, 1]]), (1, 2): np.array([[0, 0], [1, 1]]), (0, 2): np.array([[2, 1]])}
    tracks = build_tracks({0: 3, 1: 2, 2: 2}, matches)
    assert tracks.num_tracks == 1
    assert sorted(zip(tracks.frame, tracks.keypoint)) == [(0, 0), (1, 0), (2, 0)]


def test_bundle_adjustment_recovers_perturbed_rotations_exactly():
    xy, matches, V = synthetic_correspondences(noise_px=0.0)
    true_R = V[:, :3, :3]
    tracks = build_tracks({f: len(k) for f, k in xy.items()}, matches)
    obs_px = np.concatenate([xy[f][tracks.keypoint[tracks.frame == f]] for f in range(N_FRAMES)]) * FOCAL_PX
    order = np.argsort(tracks.frame, kind="stable")
    obs = Observations(tracks.frame[order], tracks.track[order], obs_px)
    # The true points, recovered from one view's ray and its true depth, perturbed by 5 cm.
    rng = np.random.default_rng(3)
    first = np.unique(obs.track, return_index=True)[1]
    points = _points_from_truth(obs, first, V) + rng.normal(0.0, 0.05, (tracks.num_tracks, 3))
    start = Rotation.from_rotvec(rng.normal(0.0, np.radians(1.0), (N_FRAMES, 3))).as_matrix() @ true_R
    start[0] = true_R[0]
    K = np.diag([FOCAL_PX, FOCAL_PX, 1.0])
    R, X = bundle_adjust(start, points, obs, RADIUS_M, K, 0, 1.0, 100)
    assert rotation_errors_deg(R, true_R).max() < 1e-3
    assert np.abs(reprojection_px(R, X, obs, RADIUS_M, K)).max() < 1e-4


def test_reconstruction_from_noisy_correspondences_recovers_rotations():
    xy, matches, V = synthetic_correspondences(noise_px=0.3)
    rec = reconstruct(xy, matches, list(range(N_FRAMES)), N_FRAMES, np.array([FOCAL_PX, FOCAL_PX]), RADIUS_M,
                      V[0, :3, :3], SphereSolverConfig())
    assert rec.registered.all()
    assert rotation_errors_deg(rec.rotations, V[:, :3, :3]).max() < 0.5
    assert np.median(distance_to_walls_m(rec.points + MOTION_CENTRE_M)) < 0.05


@pytest.fixture(scope="module")
def room(tmp_path_factory) -> Capture:
    return Capture.load(write_box_room(tmp_path_factory.mktemp("room"), n_frames=N_FRAMES))


def test_registered_under_its_name():
    assert get("init", "spherical_sfm") is SphericalSfmInit


def test_images_give_rotations_poses_and_points(room):
    result = SphericalSfmInit().run(room)
    true = room.viewmats(gt=True)
    assert result.viewmats.shape == (N_FRAMES, 4, 4)
    assert rotation_errors_deg(result.viewmats[:, :3, :3], true[:, :3, :3]).max() < 0.5
    centres = -np.einsum("nji,nj->ni", result.viewmats[:, :3, :3], result.viewmats[:, :3, 3])
    true_centres = -np.einsum("nji,nj->ni", true[:, :3, :3], true[:, :3, 3])
    assert np.abs(centres - true_centres).max() < 0.005
    assert result.stats["num_structure_frames"] == len(room.train_indices)
    assert result.stats["num_resected_frames"] + result.stats["num_chained_frames"] == len(room.test_indices)
    assert len(result.points) > 500 and np.median(distance_to_walls_m(result.points.means)) < 0.05


def test_textureless_capture_is_a_clear_error(tmp_path):
    blank = Capture.load(write_box_room(tmp_path, n_frames=8, textured=False))
    with pytest.raises(InitError, match="too few features"):
        SphericalSfmInit().run(blank)


def _points_from_truth(obs: Observations, first: np.ndarray, V: np.ndarray) -> np.ndarray:
    """True world points of each track (sphere frame) from its first observation."""
    pts = np.zeros((len(first), 3))
    for t, m in enumerate(first):
        Vf = V[obs.camera[m]]
        ray = np.append(obs.px[m] / FOCAL_PX, 1.0)
        # Depth along the ray to the box wall, from the true pose.
        origin = -Vf[:3, :3].T @ Vf[:3, 3]
        d = Vf[:3, :3].T @ ray
        bound = np.where(d > 0, HALF_EXTENTS_M, -HALF_EXTENTS_M)
        s = np.min((bound - origin) / d)
        pts[t] = origin + s * d - MOTION_CENTRE_M
    return pts
