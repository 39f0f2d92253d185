"""Analytic test scenes written as capture folders: a box room (six planes) and a spherical room
(no plane), traced exactly by ray-surface intersection, with lighthouse cameras on a circle
looking outward. Priors are exact unless a test perturbs them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lhgs.data.capture import Capture, Intrinsics
from lhgs.data.writer import FrameRecord, write_capture
from lhgs.geometry.convention import GL_TO_CV, backproject_zdepth, normals_gl_to_cv
from lhgs.init.scaffold.planar_shift import ShiftConfig

# Box room bounds (metres, world y up); asymmetric so that no two walls are equally far.
BOX_MIN = np.array([-2.0, -1.2, -1.9])
BOX_MAX = np.array([1.7, 1.4, 2.1])
# Six planes n . x = d with inward normals (towards the cameras inside).
BOX_PLANES = [(np.eye(3)[a] * s, s * (BOX_MIN if s > 0 else BOX_MAX)[a]) for a in range(3) for s in (1.0, -1.0)]
# Exact priors carry no smooth wave to bias a frame's planar shift, so every frame whose planes
# fix it at all keeps it; the default threshold (ShiftConfig.min_total_spread) is set for the
# waves of noisy priors, and leaves the box room's frames that face a wall to their pairs.
EXACT_PRIOR_SHIFTS = ShiftConfig(min_total_spread=ShiftConfig().min_reference_spread)


@dataclass
class Traced:
    depth: np.ndarray  # [H, W] z-depth, metres
    normals_world: np.ndarray  # [H, W, 3] unit, facing the camera
    surface: np.ndarray  # [H, W] surface id (plane index; 0 for the sphere)
    points_world: np.ndarray  # [H, W, 3]


def lighthouse_c2w(yaw_rad: float, radius_m: float = 0.25, pitch_rad: float = 0.0) -> np.ndarray:
    """OpenGL camera-to-world of a camera on a horizontal circle looking outward."""
    forward = np.array([np.sin(yaw_rad) * np.cos(pitch_rad), np.sin(pitch_rad), np.cos(yaw_rad) * np.cos(pitch_rad)])
    up_hint = np.array([0.0, 1.0, 0.0])
    z = -forward
    x = np.cross(up_hint, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c2w = np.eye(4)
    c2w[:3, :3] = np.stack([x, y, z], axis=1)
    c2w[:3, 3] = radius_m * np.array([np.sin(yaw_rad), 0.0, np.cos(yaw_rad)])
    return c2w


def world_rays(c2w_gl: np.ndarray, K: np.ndarray, h: int, w: int) -> np.ndarray:
    """[H, W, 3] world directions of the pixel rays, scaled so that camera z-depth 1 = unit step."""
    rot_cv = c2w_gl[:3, :3] @ GL_TO_CV
    return backproject_zdepth(np.ones((h, w)), K) @ rot_cv.T


def trace_box(c2w_gl: np.ndarray, K: np.ndarray, h: int, w: int) -> Traced:
    origin, rays = c2w_gl[:3, 3], world_rays(c2w_gl, K, h, w)
    ts = []
    for n, d in BOX_PLANES:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (d - n @ origin) / (rays @ n)
        ts.append(np.where(t > 0, t, np.inf))
    ts = np.stack(ts, -1)
    surface = ts.argmin(-1)
    depth = ts.min(-1)
    normals = np.stack([n for n, _ in BOX_PLANES])[surface]
    return Traced(depth, normals, surface, origin + rays * depth[..., None])


def trace_sphere(c2w_gl: np.ndarray, K: np.ndarray, h: int, w: int, radius_m: float = 1.0) -> Traced:
    """A spherical room of ``radius_m`` centred at the world origin (the cameras are inside)."""
    origin, rays = c2w_gl[:3, 3], world_rays(c2w_gl, K, h, w)
    a = (rays * rays).sum(-1)
    b = 2.0 * rays @ origin
    c = origin @ origin - radius_m**2
    depth = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    points = origin + rays * depth[..., None]
    return Traced(depth, -points / radius_m, np.zeros((h, w), np.int64), points)


def _colors(traced: Traced) -> np.ndarray:
    """uint8 [H, W, 3]: a base colour per surface times a 25 cm checker, so images have texture."""
    base = np.array([[200, 80, 60], [60, 180, 90], [70, 90, 200], [210, 200, 70], [160, 70, 170], [70, 190, 190]],
                    float)
    checker = (np.floor(traced.points_world / 0.25).astype(np.int64).sum(-1) % 2) * 0.35 + 0.65
    return np.clip(base[traced.surface % 6] * checker[..., None], 0, 255).astype(np.uint8)


PriorDepthFn = Callable[[int, np.ndarray], np.ndarray]


def write_room(
    root: Path,
    n_frames: int = 24,
    width: int = 80,
    height: int = 60,
    yaws_rad: np.ndarray | None = None,
    scene: str = "box",
    prior_depth: PriorDepthFn | None = None,
    all_train: bool = True,
    device_offsets_m: np.ndarray | None = None,
    prior_depth_space: str = "depth",
    metric_priors: bool | None = None,
) -> Capture:
    """Write a lighthouse capture of the analytic room; ``prior_depth(i, gt_depth)`` perturbs priors
    (written as ``prior_depth_space``) and ``device_offsets_m`` [n_frames, 3] (world, metres) moves
    the device camera centres off the true ones (drift); ``metric_priors`` declares the priors
    metric (``prior_depth_metric``), as LiDAR's are (None: when they are the exact depth)."""
    intr = Intrinsics(width, height, 0.5 * width, 0.5 * width, width / 2, height / 2)
    K = intr.K()
    yaws = np.linspace(0.0, 2 * np.pi, n_frames, endpoint=False) if yaws_rad is None else np.asarray(yaws_rad)
    trace = trace_box if scene == "box" else trace_sphere
    frames = []
    for i, yaw in enumerate(yaws):
        c2w = lighthouse_c2w(float(yaw))
        traced = trace(c2w, K, height, width)
        w2c_rot_cv = (c2w[:3, :3] @ GL_TO_CV).T
        normals_cam_gl = normals_gl_to_cv(traced.normals_world @ w2c_rot_cv.T)
        depth = traced.depth.astype(np.float32)
        prior = depth if prior_depth is None else prior_depth(i, depth)
        maps = {
            "depth_file_path": depth,
            "normal_file_path": normals_cam_gl.astype(np.float32),
            "prior_depth_file_path": np.asarray(prior, np.float32),
            "prior_normal_file_path": normals_cam_gl.astype(np.float32),
        }
        device = c2w.copy()
        if device_offsets_m is not None:
            device[:3, 3] += device_offsets_m[i]
        frames.append(FrameRecord(_colors(traced), device, "train" if all_train else None, c2w, maps))
    metric = prior_depth is None and prior_depth_space == "depth" if metric_priors is None else metric_priors
    write_capture(root, intr, frames, {"scene": scene}, prior_depth_space, prior_depth_metric=metric)
    return Capture.load(root)


def box_distance(points: np.ndarray) -> np.ndarray:
    """[N] distance (metres) of points [N, 3] to the nearest wall of the box room."""
    return np.min(np.abs(np.stack([points @ n - d for n, d in BOX_PLANES], -1)), axis=-1)


def box_scale(points: np.ndarray) -> float:
    """The median over points [N, 3] of their distance from the room's centre (the cameras'
    circle) over the wall's along the same direction: 1 for a metric scaffold; a scaffold scaled
    by s about the cameras gives s to within (s - 1) times the circle's radius over the wall distance."""
    radius = np.linalg.norm(points, axis=1)
    direction = points / radius[:, None]
    with np.errstate(divide="ignore"):
        hits = np.stack([d / (direction @ n) for n, d in BOX_PLANES], -1)  # n . (t u) = d
    wall = np.min(np.where(hits > 0, hits, np.inf), axis=-1)
    return float(np.median(radius / wall))


def box_plane_ids(points: np.ndarray) -> np.ndarray:
    """[N] index into BOX_PLANES of the wall nearest each point."""
    return np.argmin(np.abs(np.stack([points @ n - d for n, d in BOX_PLANES], -1)), axis=-1)


def warped_prior(rel: float):
    """A ``prior_depth`` bending each frame's true depth by a smooth frame-specific wave of relative
    amplitude ``rel`` along the image width (frame 0 exact: it sets the scale)."""

    def warp(i: int, z: np.ndarray) -> np.ndarray:
        if i == 0:
            return z
        w = z.shape[1]
        u = (np.arange(w) + 0.5) / w
        phase = 2.0 * np.pi * ((0.618 * i) % 1.0)
        return z * (1.0 + rel * np.cos(2.0 * np.pi * 0.7 * u + phase))[None, :]

    return warp
