"""Structure from motion on a sphere: rotations and points from matched keypoints.

Pipeline (after Ventura, ECCV 2016): relative rotations of matched pairs under the
spherical constraint, rotation averaging, track triangulation, then bundle adjustment
of rotations and points at a fixed radius. Frames left out of the structure (test
frames, or training frames the pair graph did not reach) are then registered one by one
against the points with a rotation-only resection, since on the sphere a pose is a
rotation. Everything here works in the sphere frame (motion centre at the origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from lhgs.init.sfm import relative_rotation
from lhgs.init.sfm.rotation_averaging import average_rotations
from lhgs.init.sfm.sphere_bundle import Observations, bundle_adjust, reprojection_px
from lhgs.init.sfm.sphere_camera import centres, to_camera
from lhgs.init.sfm.tracks import Tracks, build_tracks
from lhgs.init.sfm.triangulation import triangulate_rays

Matches = dict[tuple[int, int], np.ndarray]  # (i < j) -> [K, 2] keypoint indices


@dataclass
class SphereSolverConfig:
    # Inlier threshold (pixels) on Sampson and reprojection errors: SIFT on clean images
    # is sub-pixel, 2 px still admits auto-exposure and blur, not mismatches.
    inlier_threshold_px: float = 2.0
    # A pair needs this many inliers to give a relative rotation; 20 points pin a
    # 3-parameter rotation well and reject pairs linked by a few repeated-texture matches.
    min_pair_inliers: int = 20
    # Tracks whose rays meet at a smaller angle (degrees) are too poorly conditioned in
    # depth to keep (COLMAP's default as well).
    min_tri_angle_deg: float = 1.5
    # Huber scale (pixels) of the bundle adjustment: about the SIFT localisation noise.
    ba_loss_scale_px: float = 1.0
    # Bundle-adjust, drop outlier observations, repeat: two rounds settle (a third
    # changed rotations by < 0.01 degrees on the synthetic rooms).
    ba_rounds: int = 2
    # Levenberg-Marquardt iterations per bundle adjustment; it converges in 10-30 from
    # averaged rotations and stops earlier on convergence.
    max_ba_iterations: int = 100
    # A frame is registered by resection only with this many inlier 2D-3D matches.
    min_registration_inliers: int = 12

    def validate(self) -> None:
        if self.inlier_threshold_px <= 0 or self.ba_loss_scale_px <= 0 or self.min_tri_angle_deg < 0:
            raise ValueError("inlier_threshold_px and ba_loss_scale_px must be > 0, min_tri_angle_deg >= 0")
        if (self.min_pair_inliers < 5 or self.min_registration_inliers < 3 or self.ba_rounds < 1
                or self.max_ba_iterations < 1):
            raise ValueError("min_pair_inliers >= 5, min_registration_inliers >= 3, ba_rounds >= 1, "
                             "max_ba_iterations >= 1")


@dataclass
class SphereReconstruction:
    rotations: np.ndarray  # [N, 3, 3] OpenCV world-to-camera, sphere frame; meaningful where registered
    registered: np.ndarray  # [N] bool: frames in the structure
    points: np.ndarray  # [T, 3] metres, sphere frame
    tracks: Tracks  # the observations of the points
    residual_px: np.ndarray  # [M] reprojection error of each observation


def reconstruct(xy: dict[int, np.ndarray], matches: Matches, frames: list[int], n_frames: int, focal_px: np.ndarray,
                radius_m: float, root_rotation: np.ndarray, cfg: SphereSolverConfig) -> SphereReconstruction | None:
    """Structure from the ``frames`` (normalised keypoints xy: frame -> [M, 2]); focal_px
    [2] converts normalised errors to pixels. The first of ``frames`` with a usable pair
    gets ``root_rotation``. Returns None when no pair is usable."""
    focal = float(np.mean(focal_px))
    relative, inlier_matches, weights = {}, {}, {}
    for (i, j), m in matches.items():
        if i not in frames or j not in frames or len(m) < cfg.min_pair_inliers:
            continue
        R_ij, inliers = relative_rotation.estimate(xy[i][m[:, 0]], xy[j][m[:, 1]], focal, cfg.inlier_threshold_px)
        if inliers.sum() >= cfg.min_pair_inliers:
            relative[(i, j)], inlier_matches[(i, j)], weights[(i, j)] = R_ij, m[inliers], float(inliers.sum())
    used = {f for pair in relative for f in pair}
    if not used:
        return None
    root = next(f for f in frames if f in used)
    rotations, registered = average_rotations(n_frames, relative, weights, root, root_rotation)
    cams = np.flatnonzero(registered)
    tracks = build_tracks({f: len(xy[f]) for f in cams}, inlier_matches)
    points, _ = triangulate_rays(*_rays(tracks, xy, rotations, radius_m), tracks.num_tracks)
    tracks, points, residual = _drop_outliers(tracks, points, xy, rotations, radius_m, focal_px, cfg)
    camera_of_frame = np.full(n_frames, -1)
    camera_of_frame[cams] = np.arange(len(cams))
    for _ in range(cfg.ba_rounds):
        obs = Observations(camera_of_frame[tracks.frame], tracks.track, _pixels(tracks, xy, focal_px))
        rotations[cams], points = bundle_adjust(rotations[cams], points, obs, radius_m, _focal_K(focal_px),
                                                int(camera_of_frame[root]), cfg.ba_loss_scale_px, cfg.max_ba_iterations)
        tracks, points, residual = _drop_outliers(tracks, points, xy, rotations, radius_m, focal_px, cfg)
    return SphereReconstruction(rotations, registered, points, tracks, residual)


def register_frame(recon: SphereReconstruction, frame: int, xy: dict[int, np.ndarray], matches: Matches,
                   focal_px: np.ndarray, radius_m: float, cfg: SphereSolverConfig) -> tuple[np.ndarray, int] | None:
    """Rotation [3, 3] of one more frame from its matches to the structure's keypoints,
    and its number of inlier 2D-3D matches; None when there are too few."""
    track_of = {f: np.full(len(xy[f]), -1) for f in np.flatnonzero(recon.registered)}
    for f, kp, t in zip(recon.tracks.frame, recon.tracks.keypoint, recon.tracks.track):
        track_of[f][kp] = t
    kp_q, pts, best_pair = [], [], (0, None)
    for (i, j), m in matches.items():
        if frame not in (i, j) or (j if i == frame else i) not in track_of:
            continue
        other, m_q, m_o = (j, m[:, 0], m[:, 1]) if i == frame else (i, m[:, 1], m[:, 0])
        t = track_of[other][m_o]
        kp_q.append(m_q[t >= 0])
        pts.append(t[t >= 0])
        if len(m) > best_pair[0]:
            best_pair = (len(m), (other, m_o, m_q))
    if best_pair[1] is None:
        return None
    kp_q, tracks = np.concatenate(kp_q), np.concatenate(pts)
    kp_q, first = np.unique(kp_q, return_index=True)  # one 3D point per keypoint
    tracks = tracks[first]
    if len(kp_q) < cfg.min_registration_inliers:
        return None
    other, m_o, m_q = best_pair[1]
    R_oq, _ = relative_rotation.estimate(xy[other][m_o], xy[frame][m_q], float(np.mean(focal_px)),
                                         cfg.inlier_threshold_px)
    obs = Observations(np.zeros(len(kp_q), dtype=np.int64), np.arange(len(kp_q)), xy[frame][kp_q] * focal_px)
    K, X = _focal_K(focal_px), recon.points[tracks]

    def residuals(rotvec: np.ndarray) -> np.ndarray:
        return reprojection_px(Rotation.from_rotvec(rotvec).as_matrix()[None], X, obs, radius_m, K).ravel()

    fit = least_squares(residuals, Rotation.from_matrix(R_oq @ recon.rotations[other]).as_rotvec(), loss="huber",
                        f_scale=cfg.ba_loss_scale_px)
    err = np.linalg.norm(fit.fun.reshape(-1, 2), axis=1)
    n_inliers = int((err < cfg.inlier_threshold_px).sum())
    if n_inliers < cfg.min_registration_inliers:
        return None
    return Rotation.from_rotvec(fit.x).as_matrix(), n_inliers


def _rays(tracks: Tracks, xy: dict[int, np.ndarray], rotations: np.ndarray,
          radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World origins [M, 3], unit directions [M, 3] and track ids [M] of the observation rays."""
    bearings = np.column_stack([_normalised(tracks, xy), np.ones(len(tracks.frame))])
    R = rotations[tracks.frame]
    dirs = np.einsum("mji,mj->mi", R, bearings)  # R^T b: camera to world
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return centres(R, radius_m), dirs, tracks.track


def _drop_outliers(tracks: Tracks, points: np.ndarray, xy: dict[int, np.ndarray], rotations: np.ndarray,
                   radius_m: float, focal_px: np.ndarray,
                   cfg: SphereSolverConfig) -> tuple[Tracks, np.ndarray, np.ndarray]:
    """Keep observations in front of their camera and within the inlier threshold, then
    tracks with two or more of them and a wide enough triangulation angle."""
    obs = Observations(tracks.frame, tracks.track, _pixels(tracks, xy, focal_px))
    err = np.linalg.norm(reprojection_px(rotations, points, obs, radius_m, _focal_K(focal_px)), axis=1)
    depth = to_camera(rotations[tracks.frame], points[tracks.track], radius_m)[:, 2]
    keep = (err < cfg.inlier_threshold_px) & (depth > 0)
    tracks, kept = tracks.subset(keep)
    points = points[kept]
    _, angle_deg = triangulate_rays(*_rays(tracks, xy, rotations, radius_m), tracks.num_tracks)
    wide = angle_deg >= cfg.min_tri_angle_deg
    tracks, kept = tracks.subset(wide[tracks.track])
    obs = Observations(tracks.frame, tracks.track, _pixels(tracks, xy, focal_px))
    points = points[kept]
    residual = np.linalg.norm(reprojection_px(rotations, points, obs, radius_m, _focal_K(focal_px)), axis=1)
    return tracks, points, residual


def _normalised(tracks: Tracks, xy: dict[int, np.ndarray]) -> np.ndarray:
    out = np.zeros((len(tracks.frame), 2))
    for f in np.unique(tracks.frame):
        sel = tracks.frame == f
        out[sel] = xy[f][tracks.keypoint[sel]]
    return out


def _pixels(tracks: Tracks, xy: dict[int, np.ndarray], focal_px: np.ndarray) -> np.ndarray:
    """Undistorted pixel offsets from the principal point [M, 2]: the BA's measurements."""
    return _normalised(tracks, xy) * focal_px


def _focal_K(focal_px: np.ndarray) -> np.ndarray:
    """Camera matrix of ``_pixels``: the principal point is at the origin."""
    return np.diag([focal_px[0], focal_px[1], 1.0])
