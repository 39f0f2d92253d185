"""Camera pose errors of estimated against true poses, after removing the gauge.

A reconstruction fixes its world frame (and, from images alone, its scale) only up to a
similarity, so the estimate is first aligned to the truth:

- **orient** (the default): the rotation from the cameras' orientations, the chordal L2 mean
  of R_gt R_est^T, then the scale and translation by least squares on the centres given that
  rotation. A lighthouse sweep's centres span a circle of 20-30 cm, so a centre-based
  (Umeyama) rotation turns by about (centre error / radius): 2.5 cm of drift tilts it by
  ~6 degrees and charges that to every frame. The orientations fix it to a fraction of a degree.
- **sim3 / se3** (``gauge="centres"``): Umeyama's least-squares similarity (or, with
  ``with_scale=False``, rigid transform) taking the estimated camera centres onto the
  true ones over all given frames, the convention of SLAM benchmarks (ATE).
- **rotation** (fallback): with fewer than 3 frames, or centres that are coincident or
  collinear (a pure-rotation sweep; lighthouse captures come close), the centres cannot
  fix the rotation about their line. The rotation is then the chordal L2 mean of the
  per-frame relative rotations R_gt R_est^T (camera-to-world), projected onto SO(3) by
  SVD; the translation matches the centroids; the scale is 1.

Errors per frame: the geodesic angle of R_est_aligned^T R_gt (world-to-camera) in
degrees, and the distance between aligned and true camera centres in centimetres (poses
are in metres).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# Spread (RMS distance along the second principal axis) below which the camera centres
# count as collinear or coincident: a numerical zero for centres in metres.
MIN_SPREAD_M = 1e-6


def pose_errors(
    est: np.ndarray, gt: np.ndarray, with_scale: bool = True, min_spread_m: float = MIN_SPREAD_M,
    gauge: str = "orient",
) -> dict:
    """Per-frame and summary errors of ``est`` against ``gt``, both OpenCV world-to-camera
    [F, 4, 4] in metres.

    Returns ``rot_deg`` and ``trans_cm`` (lists, one per frame), their ``_mean`` and
    ``_median``, ``scale`` (the alignment's scale applied to the estimate: 1 unless
    ``with_scale`` and the centres fix it) and ``gauge`` ("sim3", "se3" or "rotation",
    the alignment used).
    """
    est = np.asarray(est, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4) or len(est) == 0:
        raise ValueError(f"est {est.shape} and gt {gt.shape} must both be [F, 4, 4] with F > 0")
    rot_est, c_est = _camera_to_world(est)
    rot_gt, c_gt = _camera_to_world(gt)
    degenerate = len(est) < 3 or min(_second_spread(c_est), _second_spread(c_gt)) < min_spread_m
    if degenerate or gauge == "orient":
        rot = _mean_rotation(rot_gt @ np.swapaxes(rot_est, 1, 2))
        scale = _centre_scale(c_est @ rot.T, c_gt) if with_scale and not degenerate else 1.0
        shift = c_gt.mean(0) - scale * rot @ c_est.mean(0)
        gauge = "rotation" if degenerate else "orient"
    else:
        scale, rot, shift = umeyama(c_est, c_gt, with_scale)
        gauge = "sim3" if with_scale else "se3"
    rot_aligned = rot @ rot_est  # [F, 3, 3] camera-to-world
    c_aligned = scale * c_est @ rot.T + shift  # [F, 3]
    rot_deg = np.degrees(Rotation.from_matrix(np.swapaxes(rot_aligned, 1, 2) @ rot_gt).magnitude())
    trans_cm = 100.0 * np.linalg.norm(c_aligned - c_gt, axis=1)
    return {
        "rot_deg": rot_deg.tolist(),
        "trans_cm": trans_cm.tolist(),
        "rot_deg_mean": float(rot_deg.mean()),
        "trans_cm_mean": float(trans_cm.mean()),
        "rot_deg_median": float(np.median(rot_deg)),
        "trans_cm_median": float(np.median(trans_cm)),
        "scale": float(scale),
        "gauge": gauge,
    }


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares (s, R, t) minimising sum |dst_i - (s R src_i + t)|^2 over points
    [N, 3] (Umeyama 1991); s = 1 when ``with_scale`` is False."""
    mu_src, mu_dst = src.mean(0), dst.mean(0)
    a, b = src - mu_src, dst - mu_dst
    cov = b.T @ a / len(src)  # [3, 3]
    u, d, vt = np.linalg.svd(cov)
    # Flip the weakest axis if needed so that R is a rotation, not a reflection.
    sign = np.ones(3)
    sign[2] = np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0
    rot = (u * sign) @ vt
    scale = float((d * sign).sum() / (a**2).sum() * len(src)) if with_scale else 1.0
    return scale, rot, mu_dst - scale * rot @ mu_src


def _centre_scale(src: np.ndarray, dst: np.ndarray) -> float:
    """Least-squares scale of centred ``src`` [F, 3] onto centred ``dst`` [F, 3]."""
    a, b = src - src.mean(0), dst - dst.mean(0)
    return float((a * b).sum() / max((a * a).sum(), 1e-300))


def _camera_to_world(viewmats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera [F, 4, 4] -> camera-to-world rotations [F, 3, 3] and centres [F, 3]."""
    rot = np.swapaxes(viewmats[:, :3, :3], 1, 2)
    centres = -(rot @ viewmats[:, :3, 3:])[..., 0]
    return rot, centres


def _second_spread(points: np.ndarray) -> float:
    """RMS distance of points [N, 3] along their second principal axis (0 when collinear)."""
    if len(points) < 2:
        return 0.0
    s = np.linalg.svd(points - points.mean(0), compute_uv=False)
    return float(s[1] / np.sqrt(len(points)))


def _mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations [F, 3, 3]: the rotation nearest their sum."""
    u, _, vt = np.linalg.svd(rotations.sum(0))
    sign = np.array([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    return (u * sign) @ vt
