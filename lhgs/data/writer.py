"""Writes a capture folder in the format ``Capture.load`` reads (docs/capture_format.md).

Output is deterministic: the same inputs give byte-identical files (PNG through OpenCV
with fixed compression, ``.npy`` through numpy, JSON with a fixed key order).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lhgs.data.capture import SENSOR_DEPTH, TRANSFORMS, Exposure, Intrinsics

# Sub-folder and per-frame key of each optional map.
MAP_FOLDERS = {
    "depth_file_path": "depth",
    "normal_file_path": "normal",
    "prior_depth_file_path": "priors/depth",
    "prior_normal_file_path": "priors/normal",
    SENSOR_DEPTH: "sensor/depth",
}


@dataclass
class FrameRecord:
    """One frame to write. Arrays: image [H, W, 3] uint8 sRGB; maps float32 [H, W] or [H, W, 3]."""

    image: np.ndarray
    c2w_gl: np.ndarray  # [4, 4] device pose, OpenGL camera-to-world
    split: str | None = None
    gt_c2w_gl: np.ndarray | None = None
    maps: dict[str, np.ndarray] = field(default_factory=dict)  # MAP_FOLDERS key -> array
    exposure: Exposure | None = None
    timestamp: float | None = None
    intrinsics: Intrinsics | None = None  # the frame's own, written where they differ from the top level's


def write_capture(root: str | Path, intrinsics: Intrinsics, frames: Iterable[FrameRecord],
                  scene_info: dict[str, Any] | None = None, prior_depth_space: str = "depth",
                  prior_sources: dict[str, str] | None = None, prior_depth_metric: bool = False) -> Path:
    """Write ``frames`` under ``root``; returns the path of transforms.json.

    ``prior_depth_space`` is written only when it is not the default ``depth``, so captures
    with depth-space priors keep the layout they always had.

    ``frames`` is consumed once, in order: a generator keeps only one frame in memory.

    transforms.json is written last, through a temporary file, so an interrupted write
    never leaves a capture that looks complete.
    """
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    entries = []
    for i, rec in enumerate(frames):
        name = f"{i:04d}"
        own = rec.intrinsics or intrinsics
        if rec.image.dtype != np.uint8 or rec.image.shape != (own.height, own.width, 3):
            raise ValueError(f"frame {i}: image must be uint8 [{own.height}, {own.width}, 3], "
                             f"got {rec.image.dtype} {rec.image.shape}")
        cv2.imwrite(str(root / "images" / f"{name}.png"), rec.image[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 6])
        entry: dict[str, Any] = {"file_path": f"images/{name}.png", "transform_matrix": _rows(rec.c2w_gl)}
        top, mine = _intrinsic_keys(intrinsics), _intrinsic_keys(own)
        entry.update({k: v for k, v in mine.items() if v != top[k]})
        if rec.gt_c2w_gl is not None:
            entry["gt_transform_matrix"] = _rows(rec.gt_c2w_gl)
        if rec.split is not None:
            entry["split"] = rec.split
        for key, arr in rec.maps.items():
            folder = MAP_FOLDERS[key]
            (root / folder).mkdir(parents=True, exist_ok=True)
            np.save(root / folder / f"{name}.npy", np.ascontiguousarray(arr, dtype=np.float32))
            entry[key] = f"{folder}/{name}.npy"
        if rec.exposure is not None:
            entry["exposure"] = {"gain": [float(g) for g in rec.exposure.gain],
                                 "bias": [float(b) for b in rec.exposure.bias]}
        if rec.timestamp is not None:
            entry["timestamp"] = float(rec.timestamp)
        entries.append(entry)
    meta: dict[str, Any] = {**_intrinsic_keys(intrinsics), "camera_model": intrinsics.camera_model}
    if intrinsics.camera_model == "OPENCV":
        meta.update(dict(zip(("k1", "k2", "p1", "p2"), intrinsics.distortion)))
    if prior_depth_space != "depth":
        meta["prior_depth_space"] = prior_depth_space
    if prior_sources:
        meta["prior_sources"] = dict(prior_sources)
    if prior_depth_metric:
        meta["prior_depth_metric"] = True
    meta["frames"] = entries
    if scene_info:
        meta["scene_info"] = scene_info
    path = root / TRANSFORMS
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    tmp.replace(path)
    return path


def quantize_8bit(srgb: np.ndarray) -> np.ndarray:
    """sRGB values in [0, 1] -> uint8 with round-to-nearest (the phone's JPEG/PNG encoder); the
    inverse of ``Capture.image`` for an 8-bit image, exactly."""
    return np.round(np.clip(srgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def _intrinsic_keys(intr: Intrinsics) -> dict[str, Any]:
    return {"w": intr.width, "h": intr.height, "fl_x": intr.fx, "fl_y": intr.fy, "cx": intr.cx, "cy": intr.cy}


def _rows(mat: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(mat, dtype=np.float64)]
