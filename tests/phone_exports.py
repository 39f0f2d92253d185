"""Phone exports written by the tests from a capture's images and device poses, with its priors
and ground truth dropped: NeRFCapture's offline layout (extensionless image paths, per-frame
intrinsics, LiDAR depth PNGs at the sensor's resolution with `depth_integer_scale`, timestamps,
no split) and a nerfstudio-style folder (JPEG images, one frame with its own intrinsics, no split)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from lhgs.data.capture import Capture
from lhgs.data.writer import quantize_8bit

# NeRFCapture's depth PNG unit in metres (its `depth_integer_scale`): 0.1 mm.
DEPTH_UNIT_M = 1e-4


def _intrinsics(capture: Capture, i: int) -> dict:
    intr = capture.frames[i].intrinsics
    return {"w": intr.width, "h": intr.height, "fl_x": intr.fx, "fl_y": intr.fy, "cx": intr.cx, "cy": intr.cy}


def _image_u8(capture: Capture, i: int) -> np.ndarray:
    return quantize_8bit(capture.image(i))[..., ::-1]  # BGR for OpenCV


def write_nerfcapture(capture: Capture, out: Path, sensor_scale: float = 0.5) -> Path:
    """``capture`` as a NeRFCapture offline export in ``out``: its true depth, at ``sensor_scale``
    of the image size (nearest pixel), stands in for the LiDAR map."""
    (out / "images").mkdir(parents=True)
    frames = []
    for f in capture.frames:
        cv2.imwrite(str(out / "images" / f"{f.index}.png"), _image_u8(capture, f.index))
        depth = capture.gt_depth(f.index)
        size = (max(1, round(depth.shape[1] * sensor_scale)), max(1, round(depth.shape[0] * sensor_scale)))
        sensor = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
        cv2.imwrite(str(out / "images" / f"{f.index}.depth.png"), np.rint(sensor / DEPTH_UNIT_M).astype(np.uint16))
        frames.append({"file_path": f"images/{f.index}", "depth_path": f"images/{f.index}.depth.png",
                       "transform_matrix": f.c2w_gl.tolist(), "timestamp": 0.5 * f.index,
                       **_intrinsics(capture, f.index)})
    meta = {**_intrinsics(capture, 0), "depth_integer_scale": DEPTH_UNIT_M, "frames": frames}
    (out / "transforms.json").write_text(json.dumps(meta))
    return out


def write_nerfstudio(capture: Capture, out: Path) -> Path:
    """``capture`` as a nerfstudio-style folder in ``out``: JPEG images, frame 1 with its focal
    length repeated slightly off the top level's, no split."""
    (out / "images").mkdir(parents=True)
    frames = []
    for f in capture.frames:
        cv2.imwrite(str(out / "images" / f"frame_{f.index:05d}.jpg"), _image_u8(capture, f.index),
                    [cv2.IMWRITE_JPEG_QUALITY, 95])
        frame = {"file_path": f"images/frame_{f.index:05d}.jpg", "transform_matrix": f.c2w_gl.tolist()}
        if f.index == 1:
            frame["fl_x"] = f.intrinsics.fx * 1.01
        frames.append(frame)
    meta = {**_intrinsics(capture, 0), "camera_model": "PINHOLE", "frames": frames}
    (out / "transforms.json").write_text(json.dumps(meta))
    return out
