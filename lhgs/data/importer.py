"""`lhgs import`: a phone export (NeRFCapture's offline dataset, or a nerfstudio-style folder
with its small variations) rewritten as a canonical capture, optionally at another resolution.

The source is read through ``Capture.load``, which accepts the variations and names each one
(``Capture.deviations``); the copy has PNG images named by frame, every frame's split written
out, the intrinsics scaled to the new size per frame, sensor depth as ``.npy`` metres at the
sensor's own resolution, and the deviations recorded in ``scene_info``. The source is only read.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from lhgs.data.capture import SENSOR_DEPTH, TRANSFORMS, Capture, Intrinsics
from lhgs.data.resize import resize
from lhgs.data.writer import FrameRecord, quantize_8bit, write_capture
from lhgs.errors import CaptureError


def import_capture(source: str | Path, out: str | Path, size: tuple[int, int] | None = None) -> Capture:
    """The capture at ``source`` written canonically to ``out`` (a new folder), its images at
    ``size`` (W, H; None keeps each frame's own); returns the written capture."""
    capture = Capture.load(source)
    out = Path(out)
    if (out / TRANSFORMS).exists():
        raise CaptureError(out / TRANSFORMS, "<file>", str(out), "exists: import writes a new capture, never over one")
    if out.resolve() == capture.root.resolve():
        raise CaptureError(out, "--out", str(out), "is the source folder: the original is kept untouched")
    own = [scaled(f.intrinsics, size) for f in capture.frames]
    info = {**capture.scene_info, "imported_from": str(capture.root), "import_deviations": capture.deviations}
    write_capture(out, own[0], _records(capture, own), info, capture.prior_depth_space, capture.prior_sources,
                  capture.prior_depth_metric)
    return Capture.load(out)


def scaled(intr: Intrinsics, size: tuple[int, int] | None) -> Intrinsics:
    """``intr`` for the image resized to ``size`` (W, H): focal lengths and principal point
    scale with each axis (pixel centres at +0.5, so a continuous coordinate scales exactly)."""
    if size is None:
        return intr
    sx, sy = size[0] / intr.width, size[1] / intr.height
    return dataclasses.replace(intr, width=size[0], height=size[1], fx=intr.fx * sx, fy=intr.fy * sy,
                               cx=intr.cx * sx, cy=intr.cy * sy)


def _records(capture: Capture, own: list[Intrinsics]) -> Iterator[FrameRecord]:
    for frame, intr in zip(capture.frames, own):
        image = quantize_8bit(capture.image(frame.index))
        shape = (intr.width, intr.height)
        # Enlarging averages nothing: linear then; shrinking averages (area), as training reads images.
        enlarge = intr.width > frame.intrinsics.width
        maps = {key: _resize_map(capture.map(frame.index, key), shape) for key in frame.maps}
        sensor = capture.sensor_depth(frame.index)
        if sensor is not None:
            maps[SENSOR_DEPTH] = sensor
        yield FrameRecord(resize(image, shape, cv2.INTER_LINEAR if enlarge else cv2.INTER_AREA), frame.c2w_gl,
                          frame.split, frame.gt_c2w_gl, maps, frame.exposure, frame.timestamp, intr)


def _resize_map(arr: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A depth or normal map at ``shape`` (W, H) by the nearest pixel: interpolating would mix
    the two sides of a depth edge into a surface that is not there."""
    return resize(arr, shape, cv2.INTER_NEAREST)
