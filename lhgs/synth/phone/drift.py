"""ARKit-like device-pose drift: independent random walks of an orientation error and a
position error, starting at zero on the first frame (ARKit's world frame is the session's
first pose). The device pose is the true pose with both errors applied:
``R_device = R_err @ R_true`` and ``t_device = t_true + t_err`` (camera-to-world).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from lhgs.synth.config import DriftConfig


def drift_walk(frames: int, dt_s: float, cfg: DriftConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """-> (orientation errors [N, 3, 3], position errors [N, 3] metres), identity / zero at frame 0.

    Each step adds an isotropic Gaussian increment whose RMS length is the configured rate
    times ``dt_s`` (hence a per-axis std of rate * dt / sqrt(3)).
    """
    rot_std = math.radians(cfg.rotation_deg_per_s) * dt_s / math.sqrt(3.0)
    trans_std = cfg.translation_m_per_s * dt_s / math.sqrt(3.0)
    rot_steps = rot_std * rng.standard_normal((frames - 1, 3))
    trans_steps = trans_std * rng.standard_normal((frames - 1, 3))
    R = np.empty((frames, 3, 3))
    R[0] = np.eye(3)
    for i, step in enumerate(Rotation.from_rotvec(rot_steps).as_matrix(), start=1):
        R[i] = step @ R[i - 1]
    t = np.concatenate([np.zeros((1, 3)), np.cumsum(trans_steps, axis=0)])
    return R, t


def apply_drift(c2w_true: np.ndarray, R_err: np.ndarray, t_err: np.ndarray) -> np.ndarray:
    """True camera-to-world [N, 4, 4] -> device camera-to-world [N, 4, 4]."""
    device = np.array(c2w_true, dtype=np.float64, copy=True)
    device[:, :3, :3] = R_err @ device[:, :3, :3]
    device[:, :3, 3] += t_err
    return device


def drift_increments(c2w_true: np.ndarray, c2w_device: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Recover the per-step increments of a capture's drift: -> (rotation angles [N-1]
    radians, translation lengths [N-1] metres)."""
    R_err = c2w_device[:, :3, :3] @ np.swapaxes(c2w_true[:, :3, :3], -1, -2)
    t_err = c2w_device[:, :3, 3] - c2w_true[:, :3, 3]
    steps = R_err[1:] @ np.swapaxes(R_err[:-1], -1, -2)
    angles = np.linalg.norm(Rotation.from_matrix(steps).as_rotvec(), axis=-1)
    return angles, np.linalg.norm(np.diff(t_err, axis=0), axis=-1)
