"""A tiny valid capture written through the real writer, for tests that break it on purpose."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lhgs.data.capture import Exposure, Intrinsics
from lhgs.data.writer import FrameRecord, write_capture

W, H = 8, 6


def yaw_c2w(yaw_rad: float, radius_m: float = 0.25) -> np.ndarray:
    """[4, 4] OpenGL camera-to-world on a lighthouse circle, looking outward."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    # Camera -z (its viewing direction) points outward along (sin, 0, -cos) in a y-up world.
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = R @ np.array([0.0, 0.0, -radius_m]) + np.array([0.0, 1.5, 0.0])
    return T


def make_capture(root: Path, n_frames: int = 9, with_maps: bool = True, explicit_split: bool = False) -> Path:
    rng = np.random.default_rng(0)
    intr = Intrinsics(W, H, 7.0, 7.0, W / 2, H / 2)
    frames = []
    for i in range(n_frames):
        pose = yaw_c2w(2 * np.pi * i / n_frames)
        normal = np.zeros((H, W, 3), np.float32)
        normal[..., 2] = 1.0
        maps = {}
        if with_maps:
            depth = rng.uniform(1.0, 3.0, (H, W)).astype(np.float32)
            maps = {
                "depth_file_path": depth,
                "normal_file_path": normal,
                "prior_depth_file_path": 0.5 * depth + 0.1,
                "prior_normal_file_path": normal,
            }
        frames.append(
            FrameRecord(
                image=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                c2w_gl=pose,
                gt_c2w_gl=pose,
                split=("test" if i % 8 == 0 else "train") if explicit_split else None,
                maps=maps,
                exposure=Exposure((1.0, 1.0, 1.0), (0.0, 0.0, 0.0)),
                timestamp=i / 30.0,
            )
        )
    write_capture(root, intr, frames, scene_info={"generator": "tests"})
    return root
