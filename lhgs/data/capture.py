"""A capture folder (``transforms.json`` plus images, optional ground truth and priors).

``Capture.load`` parses and checks ``transforms.json`` only; images and maps are read
lazily, when a run asks for them, and each read checks that file's size and contents.
Pose conventions are converted in ``lhgs.geometry.convention`` and nowhere else.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lhgs.data.prior_depth import DEFAULT_SPACE, SPACES, to_depth
from lhgs.errors import CaptureError
from lhgs.geometry.convention import c2w_gl_to_viewmat, rigidity_error

TRANSFORMS = "transforms.json"
# Tolerance on |R^T R - I| etc.: float32 round-trips of a rigid matrix stay far below it,
# a scaled or sheared matrix (a non-rigid "pose") is far above it.
RIGID_TOL = 1e-4
SPLITS = ("train", "test")
# Keys of optional per-frame maps, with the ndim and channel count each must have.
MAP_KEYS = {
    "depth_file_path": 2,
    "normal_file_path": 3,
    "prior_depth_file_path": 2,
    "prior_normal_file_path": 3,
}
# A depth sensor's map (LiDAR), at the sensor's own resolution: lhgs's key, and the key
# NeRFCapture writes. Not ground truth: it is a prior source (`lhgs priors --depth lidar`).
SENSOR_DEPTH = "sensor_depth_file_path"
NERFCAPTURE_DEPTH = "depth_path"
# Metres per unit of a 16-bit sensor depth PNG without NeRFCapture's `depth_integer_scale`:
# millimetres, the convention of nerfstudio's depth PNGs.
PNG_DEPTH_M_PER_UNIT = 1e-3
# Extensions tried, in order, for an image path written without one (NeRFCapture's habit).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")
INTRINSIC_KEYS = ("w", "h", "fl_x", "fl_y", "cx", "cy")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; the pixel (col, row) centre is at (col + 0.5, row + 0.5)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    camera_model: str = "PINHOLE"
    distortion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # k1 k2 p1 p2

    def K(self) -> np.ndarray:
        """[3, 3] float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Exposure:
    """The true per-frame affine tone of a synthetic frame: ``observed = gain * radiance + bias``
    on linear radiance, per RGB channel."""

    gain: tuple[float, float, float]
    bias: tuple[float, float, float]


@dataclass(frozen=True)
class Frame:
    index: int
    image_path: Path
    c2w_gl: np.ndarray  # [4, 4] device pose, OpenGL camera-to-world, metres
    split: str
    intrinsics: Intrinsics
    gt_c2w_gl: np.ndarray | None = None  # [4, 4] true pose (synthetic only)
    maps: dict[str, Path] = field(default_factory=dict)  # MAP_KEYS key -> file
    exposure: Exposure | None = None
    timestamp: float | None = None
    sensor_depth_path: Path | None = None  # [h, w] sensor depth at its own resolution (SENSOR_DEPTH)

    @property
    def viewmat(self) -> np.ndarray:
        """[4, 4] OpenCV world-to-camera of the device pose (the renderer's convention)."""
        return c2w_gl_to_viewmat(self.c2w_gl)

    @property
    def gt_viewmat(self) -> np.ndarray | None:
        return None if self.gt_c2w_gl is None else c2w_gl_to_viewmat(self.gt_c2w_gl)


class Capture:
    """One capture folder. Index frames by their position in capture order."""

    def __init__(self, root: Path, frames: list[Frame], scene_info: dict[str, Any],
                 prior_depth_space: str = DEFAULT_SPACE, prior_sources: dict[str, str] | None = None,
                 deviations: list[str] | None = None, depth_m_per_unit: float = PNG_DEPTH_M_PER_UNIT,
                 prior_depth_metric: bool = False):
        self.root, self.frames, self.scene_info = root, frames, scene_info
        # "depth": priors affine in z; "inverse": affine in 1/z (lhgs.data.prior_depth).
        self.prior_depth_space = prior_depth_space
        # What made each prior ("depth", "normal" -> e.g. "depth_anything_v2 (folder)"), from `lhgs priors`.
        self.prior_sources = dict(prior_sources or {})
        # How the folder departs from the canonical format, in words (`lhgs validate` lists them).
        self.deviations = list(deviations or [])
        self.depth_m_per_unit = depth_m_per_unit  # of 16-bit sensor depth PNGs
        # True: the depth priors are metres up to their errors (LiDAR, a metric network), so a
        # scale the parallax cannot tell from theirs stays theirs; False: unknown (the format's rule).
        self.prior_depth_metric = prior_depth_metric

    @classmethod
    def load(cls, root: str | Path) -> Capture:
        root = Path(root)
        path = root / TRANSFORMS
        if not path.is_file():
            raise CaptureError(path, "<file>", str(path), "missing: a capture folder needs transforms.json")
        try:
            meta = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise CaptureError(path, "<json>", str(err), "not valid JSON") from None
        if not isinstance(meta, dict):
            raise CaptureError(path, "<root>", type(meta).__name__, "expected a JSON object")
        frames_meta = meta.get("frames")
        if not isinstance(frames_meta, list) or not frames_meta:
            raise CaptureError(path, "frames", frames_meta, "must be a non-empty list of frames")
        explicit_split = any(isinstance(f, dict) and "split" in f for f in frames_meta)
        deviations = _Deviations()
        frames = [_parse_frame(root, path, meta, i, f, explicit_split, deviations) for i, f in enumerate(frames_meta)]
        space = meta.get("prior_depth_space", DEFAULT_SPACE)
        if space not in SPACES:
            raise CaptureError(path, "prior_depth_space", space, f"must be one of {', '.join(map(repr, SPACES))}")
        sources = meta.get("prior_sources", {})
        if not isinstance(sources, dict) or not all(isinstance(v, str) for v in sources.values()):
            raise CaptureError(path, "prior_sources", sources, "expected an object of strings")
        scale = meta.get("depth_integer_scale")
        m_per_unit = PNG_DEPTH_M_PER_UNIT if scale is None else _number(path, "depth_integer_scale", scale, True)
        if not explicit_split:
            deviations.add("no frame has 'split': frame i is a test view when i % 8 == 0")
        if any(f.sensor_depth_path is not None and f.sensor_depth_path.suffix == ".png" for f in frames):
            deviations.add("sensor depth PNGs: metres = value x " + (
                f"{m_per_unit:g} (depth_integer_scale)" if scale is not None else
                f"{m_per_unit:g} (no depth_integer_scale: millimetres, nerfstudio's convention)"))
        metric = meta.get("prior_depth_metric", False)
        if not isinstance(metric, bool):
            raise CaptureError(path, "prior_depth_metric", metric, "expected true or false")
        return cls(root, frames, meta.get("scene_info", {}), space, sources, deviations.lines(), m_per_unit, metric)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def train_indices(self) -> list[int]:
        return [f.index for f in self.frames if f.split == "train"]

    @property
    def test_indices(self) -> list[int]:
        return [f.index for f in self.frames if f.split == "test"]

    def has(self, key: str) -> bool:
        """Whether every frame has the optional map ``key`` (one of MAP_KEYS)."""
        return all(key in f.maps for f in self.frames)

    @property
    def has_gt_poses(self) -> bool:
        return all(f.gt_c2w_gl is not None for f in self.frames)

    def viewmats(self, indices: list[int] | None = None, gt: bool = False) -> np.ndarray:
        """[N, 4, 4] OpenCV world-to-camera matrices (device poses, or true ones with gt=True)."""
        idx = range(len(self.frames)) if indices is None else indices
        mats = [self.frames[i].gt_viewmat if gt else self.frames[i].viewmat for i in idx]
        if any(m is None for m in mats):
            raise CaptureError(self.root / TRANSFORMS, "gt_transform_matrix", None, "missing on some frames")
        return np.stack(mats) if mats else np.zeros((0, 4, 4))  # a capture without test views has none

    def image(self, i: int) -> np.ndarray:
        """[H, W, 3] float32 sRGB-encoded colours in [0, 1]."""
        frame = self.frames[i]
        img = cv2.imread(str(frame.image_path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise CaptureError(frame.image_path, f"frames[{i}].file_path", str(frame.image_path), "unreadable image")
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=-1)
        _check_size(frame, img.shape[:2], f"frames[{i}].file_path", frame.image_path)
        scale = 65535.0 if img.dtype == np.uint16 else 255.0
        return np.ascontiguousarray(img[..., 2::-1] if img.shape[2] >= 3 else img).astype(np.float32) / scale

    def map(self, i: int, key: str) -> np.ndarray | None:
        """Optional per-frame map (float32, [H, W] or [H, W, 3]), or None if absent.

        Ground-truth depth may hold 0 / non-finite values ("no value"); priors may not.
        """
        frame = self.frames[i]
        path = frame.maps.get(key)
        if path is None:
            return None
        where = f"frames[{i}].{key}"
        arr = _read_map(path, where)
        if arr.ndim != MAP_KEYS[key] or (arr.ndim == 3 and arr.shape[2] != 3):
            want = "(H, W)" if MAP_KEYS[key] == 2 else "(H, W, 3)"
            raise CaptureError(path, where, arr.shape, f"expected shape {want}")
        _check_size(frame, arr.shape[:2], where, path)
        if key.startswith("prior") and not np.isfinite(arr).all():
            bad = int((~np.isfinite(arr)).sum())
            raise CaptureError(path, where, f"{bad} non-finite values", "a prior must be finite everywhere")
        return arr

    def gt_depth(self, i: int) -> np.ndarray | None:
        """[H, W] z-depth in metres; 0 where there is no value."""
        d = self.map(i, "depth_file_path")
        return None if d is None else np.where(np.isfinite(d) & (d > 0), d, 0.0).astype(np.float32)

    def gt_normal(self, i: int) -> np.ndarray | None:
        """[H, W, 3] unit normals, camera frame, OpenGL axes, facing the camera."""
        return self.map(i, "normal_file_path")

    def prior_depth(self, i: int) -> np.ndarray | None:
        """[H, W] monocular depth prior as stored: affine in z or in 1/z (``prior_depth_space``)."""
        return self.map(i, "prior_depth_file_path")

    def prior_depth_as_depth(self, i: int) -> np.ndarray | None:
        """[H, W] the depth prior in the depth space (larger = farther; 0 = no value).

        A depth-space prior as stored; an inverse one as 1/p where p > 0, its unknown shift
        taken as 0 (the relative-depth networks' convention). That is exact up to scale only
        when the shift is 0: consumers that can fit the shift in the prior's own space (the
        plane scaffold) read ``prior_depth`` instead; scale- and shift-invariant losses take this.
        """
        prior = self.prior_depth(i)
        if prior is None or self.prior_depth_space == "depth":
            return prior
        return to_depth(prior, 1.0, 0.0, "inverse")[0].astype(np.float32)

    def prior_normal(self, i: int) -> np.ndarray | None:
        """[H, W, 3] monocular normal prior, camera frame, OpenGL axes."""
        return self.map(i, "prior_normal_file_path")

    def sensor_depth(self, i: int) -> np.ndarray | None:
        """[h, w] the depth sensor's z-depth (metres) at its own resolution, 0 where none; None if absent."""
        frame = self.frames[i]
        path = frame.sensor_depth_path
        if path is None:
            return None
        where = f"frames[{i}].{SENSOR_DEPTH}"
        arr = _read_map(path, where, self.depth_m_per_unit)
        if arr.ndim != 2:
            raise CaptureError(path, where, arr.shape, "expected shape (h, w)")
        return np.where(np.isfinite(arr) & (arr > 0), arr, 0.0).astype(np.float32)


def _read_map(path: Path, where: str, m_per_unit: float = PNG_DEPTH_M_PER_UNIT) -> np.ndarray:
    try:
        if path.suffix == ".png":  # 16-bit depth: nerfstudio's millimetres, or NeRFCapture's depth_integer_scale
            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
                raise ValueError("expected a single-channel 16-bit PNG")
            return (raw.astype(np.float64) * m_per_unit).astype(np.float32)
        if path.suffix != ".npy":
            raise ValueError("expected .npy (float32) or a 16-bit .png")
        return np.asarray(np.load(path, allow_pickle=False), dtype=np.float32)
    except (OSError, ValueError, EOFError) as err:
        raise CaptureError(path, where, str(path), f"unreadable map ({err})") from None


def _check_size(frame: Frame, hw: tuple[int, int], where: str, path: Path) -> None:
    want = (frame.intrinsics.height, frame.intrinsics.width)
    if tuple(hw) != want:
        raise CaptureError(path, where, f"{hw[1]}x{hw[0]}", f"size differs from w x h = {want[1]}x{want[0]}")


def _number(path: Path, key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CaptureError(path, key, value, "expected a finite number")
    if positive and value <= 0:
        raise CaptureError(path, key, value, "must be positive")
    return float(value)


def _intrinsics(path: Path, meta: dict, frame: dict, i: int) -> Intrinsics:
    def get(key: str) -> Any:
        if key in frame:
            return frame[key], f"frames[{i}].{key}"
        if key in meta:
            return meta[key], key
        raise CaptureError(path, key, None, f"missing (needed by frame {i})")

    vals = {}
    for key in ("w", "h", "fl_x", "fl_y", "cx", "cy"):
        value, where = get(key)
        vals[key] = _number(path, where, value, positive=key in ("w", "h", "fl_x", "fl_y"))
    for key in ("w", "h"):
        if not float(vals[key]).is_integer():
            raise CaptureError(path, key, vals[key], "image size must be a whole number of pixels")
    model = frame.get("camera_model", meta.get("camera_model", "PINHOLE"))
    if model not in ("PINHOLE", "OPENCV"):
        raise CaptureError(path, "camera_model", model, "expected PINHOLE or OPENCV")
    dist = tuple(_number(path, k, frame.get(k, meta.get(k, 0.0))) for k in ("k1", "k2", "p1", "p2"))
    return Intrinsics(int(vals["w"]), int(vals["h"]), vals["fl_x"], vals["fl_y"], vals["cx"], vals["cy"], model, dist)


def _matrix(path: Path, key: str, value: Any) -> np.ndarray:
    try:
        mat = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CaptureError(path, key, value, "expected a 4x4 matrix of numbers") from None
    if mat.shape != (4, 4):
        raise CaptureError(path, key, value, f"expected a 4x4 matrix, got shape {mat.shape}")
    if not np.isfinite(mat).all():
        raise CaptureError(path, key, value, "matrix has non-finite entries")
    err = rigidity_error(mat)
    if err > RIGID_TOL:
        raise CaptureError(path, key, value, f"not a rigid transform (error {err:.2g} > {RIGID_TOL:g})")
    return mat


class _Deviations:
    """Departures from the canonical format, counted over frames: one line each."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def add(self, line: str) -> None:
        self.counts[line] = self.counts.get(line, 0) + 1

    def lines(self) -> list[str]:
        return [line if n == 1 else f"{line} ({n} frames)" for line, n in self.counts.items()]


def _parse_frame(root: Path, path: Path, meta: dict, i: int, f: Any, explicit_split: bool,
                 deviations: _Deviations) -> Frame:
    if not isinstance(f, dict):
        raise CaptureError(path, f"frames[{i}]", f, "expected an object")
    for key in ("file_path", "transform_matrix"):
        if key not in f:
            raise CaptureError(path, f"frames[{i}].{key}", None, "missing")
    image_path = _image(root, path, i, f["file_path"], deviations)
    if any(k in f and f[k] != meta.get(k) for k in INTRINSIC_KEYS):
        deviations.add("per-frame intrinsics that differ from the top level's")
    c2w = _matrix(path, f"frames[{i}].transform_matrix", f["transform_matrix"])
    gt = f.get("gt_transform_matrix")
    gt_c2w = None if gt is None else _matrix(path, f"frames[{i}].gt_transform_matrix", gt)
    if explicit_split:
        split = f.get("split")
        if split not in SPLITS:
            raise CaptureError(path, f"frames[{i}].split", split, "expected 'train' or 'test' on every frame")
    else:
        split = "test" if i % 8 == 0 else "train"
    maps = {k: _existing(root, path, f"frames[{i}].{k}", f[k]) for k in MAP_KEYS if k in f}
    exposure = _exposure(path, i, f["exposure"]) if "exposure" in f else None
    ts = f.get("timestamp")
    timestamp = None if ts is None else _number(path, f"frames[{i}].timestamp", ts)
    sensor = _sensor_depth(root, path, i, f, deviations)
    return Frame(i, image_path, c2w, split, _intrinsics(path, meta, f, i), gt_c2w, maps, exposure, timestamp, sensor)


def _image(root: Path, path: Path, i: int, rel: Any, deviations: _Deviations) -> Path:
    """The image of frame i; a path without an extension (NeRFCapture writes "images/0") is
    resolved to the first of IMAGE_EXTENSIONS that exists, and named as a deviation."""
    key = f"frames[{i}].file_path"
    if isinstance(rel, str) and rel and not Path(rel).suffix and not (root / rel).is_file():
        for ext in IMAGE_EXTENSIONS:
            if (root / (rel + ext)).is_file():
                deviations.add(f"file_path without an extension, resolved to {ext}")
                return root / (rel + ext)
    return _existing(root, path, key, rel)


def _sensor_depth(root: Path, path: Path, i: int, f: dict, deviations: _Deviations) -> Path | None:
    if SENSOR_DEPTH in f and NERFCAPTURE_DEPTH in f:
        raise CaptureError(path, f"frames[{i}].{NERFCAPTURE_DEPTH}", f[NERFCAPTURE_DEPTH],
                           f"a frame gives {SENSOR_DEPTH} or NeRFCapture's {NERFCAPTURE_DEPTH}, not both")
    if NERFCAPTURE_DEPTH in f:
        deviations.add(f"sensor depth under NeRFCapture's '{NERFCAPTURE_DEPTH}' (lhgs: '{SENSOR_DEPTH}')")
        return _existing(root, path, f"frames[{i}].{NERFCAPTURE_DEPTH}", f[NERFCAPTURE_DEPTH])
    return _existing(root, path, f"frames[{i}].{SENSOR_DEPTH}", f[SENSOR_DEPTH]) if SENSOR_DEPTH in f else None


def _existing(root: Path, path: Path, key: str, rel: Any) -> Path:
    if not isinstance(rel, str) or not rel:
        raise CaptureError(path, key, rel, "expected a relative file path")
    target = root / rel
    if not target.is_file():
        raise CaptureError(path, key, rel, f"file not found: {target}")
    return target


def _exposure(path: Path, i: int, value: Any) -> Exposure:
    key = f"frames[{i}].exposure"
    if not isinstance(value, dict) or set(value) != {"gain", "bias"}:
        raise CaptureError(path, key, value, "expected {'gain': [r, g, b], 'bias': [r, g, b]}")
    parts = []
    for name in ("gain", "bias"):
        v = value[name]
        if not isinstance(v, list) or len(v) != 3:
            raise CaptureError(path, f"{key}.{name}", v, "expected 3 numbers")
        parts.append(tuple(_number(path, f"{key}.{name}", x) for x in v))
    return Exposure(*parts)
