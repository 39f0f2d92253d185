"""The lighthouse sweep: true camera poses, timestamps and intrinsics of a synthetic capture.

The optical centre moves on a horizontal circle around the sweep centre and the optical
axis points along the circle's radius, outward, as when a user turns on the spot with the
phone held at arm's length. World y is up.
"""

from __future__ import annotations

import math

import numpy as np

from lhgs.data.capture import Intrinsics
from lhgs.synth.config import SweepConfig
from lhgs.synth.room.primitives import Vec3


def phone_intrinsics(width: int, height: int, hfov_deg: float) -> Intrinsics:
    """Square-pixel pinhole with the principal point at the image centre."""
    fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return Intrinsics(width, height, fx, fx, width / 2.0, height / 2.0)


def yaw_step_deg(cfg: SweepConfig, frames: int) -> float:
    """Yaw between consecutive frames: a full turn does not repeat its first view, a partial
    sweep ends exactly at ``sweep_deg``."""
    return cfg.sweep_deg / frames if cfg.sweep_deg >= 360.0 else cfg.sweep_deg / (frames - 1)


def frame_interval_s(cfg: SweepConfig, frames: int) -> float:
    return yaw_step_deg(cfg, frames) / cfg.yaw_rate_deg_per_s


def look_outward(position: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """Optical centre [3] and viewing direction [3] -> OpenGL camera-to-world [4, 4] with
    no roll (camera x stays horizontal)."""
    f = forward / np.linalg.norm(forward)
    right = np.cross(f, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, up, -f, position
    return c2w


def sweep_poses(centre_m: Vec3, radius_m: float, frames: int, cfg: SweepConfig, rng: np.random.Generator) -> np.ndarray:
    """[N, 4, 4] true OpenGL camera-to-world poses of the sweep (metres)."""
    step = yaw_step_deg(cfg, frames)
    yaw = np.radians(cfg.start_yaw_deg + step * np.arange(frames))
    pitch = np.radians(cfg.pitch_jitter_deg) * rng.standard_normal(frames)
    height = cfg.height_jitter_m * rng.standard_normal(frames)
    poses = np.empty((frames, 4, 4))
    for i in range(frames):
        radial = np.array([math.sin(yaw[i]), 0.0, -math.cos(yaw[i])])
        position = np.asarray(centre_m, dtype=np.float64) + radius_m * radial + [0.0, height[i], 0.0]
        forward = math.cos(pitch[i]) * radial + [0.0, math.sin(pitch[i]), 0.0]
        poses[i] = look_outward(position, forward)
    return poses
