"""`lhgs priors`: depth and normal priors made for a capture that has none (a real phone export),
written next to its images, with their keys and sources in its ``transforms.json``.

Each source writes its own folder (``priors/depth/<source>/``, ``priors/normal/<source>/``), so
priors made earlier by another source stay on disk and the backup still points at them. The maps are written first and
``transforms.json`` last, atomically, after a one-time backup of the original
(``transforms.orig.json``): an interrupted run leaves the capture as it was.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from rich.progress import track

from lhgs.data.capture import TRANSFORMS, Capture
from lhgs.data.prior_depth import to_depth
from lhgs.data.resize import resize
from lhgs.errors import CaptureError
from lhgs.priors.depth_anything import DepthAnything, WeightsError
from lhgs.priors.normals_from_depth import normals_from_depth
from lhgs.priors.sources import DEPTH_SOURCES, NORMAL_SOURCES
from lhgs.run.atomic import write_text_atomic

BACKUP = "transforms.orig.json"


@dataclass
class PriorRequest:
    depth: str = "none"  # DEPTH_SOURCES
    normal: str = "from_depth"  # NORMAL_SOURCES
    weights: Path | None = None  # the depth network's local folder (depth_anything_v2)
    overwrite: bool = False  # replace priors the capture already holds
    device: str = "cpu"
    batch_size: int = 4

    def validate(self) -> None:
        if self.depth not in DEPTH_SOURCES:
            raise ValueError(f"--depth {self.depth!r}: choose one of {', '.join(DEPTH_SOURCES)}")
        if self.normal not in NORMAL_SOURCES:
            raise ValueError(f"--normal {self.normal!r}: choose one of {', '.join(NORMAL_SOURCES)}")
        if self.depth == "depth_anything_v2" and self.weights is None:
            raise WeightsError("--depth depth_anything_v2 needs --weights DIR, a local folder of the model's files "
                               "(nothing is downloaded)")
        if self.batch_size < 1:
            raise ValueError(f"batch_size = {self.batch_size}: must be >= 1")


@dataclass
class Written:
    depth_space: str | None = None  # the new depth priors' space, None: none written
    metric: bool = False  # whether they are metres (LiDAR, a metric network)
    sources: dict[str, str] = field(default_factory=dict)  # "depth" / "normal" -> source
    frames: int = 0


def add_priors(root: str | Path, request: PriorRequest) -> Written:
    """Make the priors ``request`` names for the capture at ``root``; see the module docstring."""
    request.validate()
    capture = Capture.load(root)
    path = capture.root / TRANSFORMS
    _refuse_existing(capture, request)
    meta = json.loads(path.read_text())
    written = Written(frames=len(capture))
    depths: list[np.ndarray] | None = None  # in the depth space (for the normals), frame order
    if request.depth != "none":
        depths, written.depth_space, source = _write_depth(capture, meta, request)
        written.metric = written.depth_space == "depth"  # LiDAR's metres, or a metric network's
        written.sources["depth"] = source
    if request.normal == "from_depth":
        inverse = (written.depth_space or capture.prior_depth_space) == "inverse"
        if depths is None:
            depths = _existing_depths(capture)
        written.sources["normal"] = _write_normals(capture, meta, depths, written.sources.get("depth"), inverse)
    if not written.sources:
        return written
    if written.depth_space is not None:
        meta["prior_depth_space"] = written.depth_space
        meta["prior_depth_metric"] = written.metric
    meta["prior_sources"] = {**meta.get("prior_sources", {}), **written.sources}
    backup = capture.root / BACKUP
    if not backup.exists():  # the first original is the one kept
        shutil.copy2(path, backup)
    write_text_atomic(path, json.dumps(meta, indent=1))
    return written


def _refuse_existing(capture: Capture, request: PriorRequest) -> None:
    for kind, key, wanted in (("depth", "prior_depth_file_path", request.depth),
                              ("normal", "prior_normal_file_path", request.normal)):
        held = [f.index for f in capture.frames if key in f.maps]
        if wanted != "none" and held and not request.overwrite:
            first = capture.frames[held[0]].maps[key]
            raise CaptureError(capture.root / TRANSFORMS, f"frames[{held[0]}].{key}", str(first),
                               f"the capture already holds {kind} priors on {len(held)} frames; "
                               "pass --overwrite to replace them")


def _write_depth(capture: Capture, meta: dict, request: PriorRequest) -> tuple[list[np.ndarray], str, str]:
    """Writes every frame's depth prior; returns them in the depth space, their space and source."""
    if request.depth == "lidar":
        maps, space, source = _lidar(capture), "depth", "lidar (sensor depth, bilinear upsampling)"
    else:
        model = DepthAnything.from_folder(request.weights, request.device)
        images = (capture.image(f.index) for f in capture.frames)
        maps, space, source = model.predict(images, request.batch_size), model.space, model.source
    out = []
    for frame, prior in track(zip(capture.frames, maps), total=len(capture), description=f"depth ({request.depth})"):
        rel = _save(capture, frame.index, f"priors/depth/{request.depth}", prior)
        meta["frames"][frame.index]["prior_depth_file_path"] = rel
        out.append(to_depth(prior, 1.0, 0.0, space)[0] if space == "inverse" else prior)
    return out, space, source


def _lidar(capture: Capture) -> Iterator[np.ndarray]:
    missing = [f.index for f in capture.frames if f.sensor_depth_path is None]
    if missing:
        raise CaptureError(capture.root / TRANSFORMS, f"frames[{missing[0]}].sensor_depth_file_path", None,
                           f"missing on {len(missing)} frames: --depth lidar needs the sensor's depth on every frame")
    for frame in capture.frames:
        size = (frame.intrinsics.width, frame.intrinsics.height)
        yield upsample_sensor_depth(capture.sensor_depth(frame.index), size)


def upsample_sensor_depth(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """[H, W] a sensor's depth [h, w] (0 = none) at ``size`` (W, H): bilinear where the four
    sensor pixels around are all valid (nearest-pixel blocks bent the fitted normals by 1.6
    degrees in median on the box room, against 1.1), the nearest sensor pixel elsewhere, so that
    a hole stays a hole and never pulls its neighbours towards 0."""
    valid = (depth > 0).astype(np.float32)
    smooth = resize(depth, size, cv2.INTER_LINEAR)
    whole = resize(valid, size, cv2.INTER_LINEAR) > 1.0 - 1e-6
    return np.where(whole, smooth, resize(depth, size, cv2.INTER_NEAREST)).astype(np.float32)


def _existing_depths(capture: Capture) -> list[np.ndarray]:
    if not capture.has("prior_depth_file_path"):
        raise CaptureError(capture.root / TRANSFORMS, "frames[].prior_depth_file_path", None,
                           "--normal from_depth needs a depth prior on every frame: make one with --depth")
    return [capture.prior_depth_as_depth(f.index) for f in capture.frames]


def _write_normals(capture: Capture, meta: dict, depths: list[np.ndarray], depth_source: str | None,
                   inverse: bool) -> str:
    """Writes every frame's normals fitted to ``depths`` (depth space, frame order); returns the
    source. An inverse prior's unknown shift is taken as 0 for the fits (it bends the normals)."""
    for frame, depth in track(zip(capture.frames, depths), total=len(capture), description="normals (from_depth)"):
        normals = normals_from_depth(depth, frame.intrinsics.K())
        rel = _save(capture, frame.index, "priors/normal/from_depth", normals)
        meta["frames"][frame.index]["prior_normal_file_path"] = rel
    origin = depth_source or capture.prior_sources.get("depth", "the capture's depth prior")
    return f"from_depth (plane fits on {origin}{'; its inverse shift taken as 0' if inverse else ''})"


def _save(capture: Capture, i: int, folder: str, arr: np.ndarray) -> str:
    (capture.root / folder).mkdir(parents=True, exist_ok=True)
    rel = f"{folder}/{i:04d}.npy"
    np.save(capture.root / rel, np.ascontiguousarray(arr, dtype=np.float32))
    return rel
