"""Full validation of a capture folder: every file is read and checked, then summarised."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lhgs.data.capture import MAP_KEYS, TRANSFORMS, Capture
from lhgs.errors import CaptureError

# A stored unit normal may deviate this much in length (float32 storage, blurred priors
# renormalised); beyond it the map is not a normal map.
UNIT_TOL = 1e-2


@dataclass
class CaptureSummary:
    root: Path
    n_frames: int
    n_train: int
    n_test: int
    width: int
    height: int
    maps: dict[str, int]  # MAP_KEYS key -> number of frames that have it
    gt_poses: int
    exposures: int
    image_formats: dict[str, int] = field(default_factory=dict)  # file suffix -> frames
    sensor_depth: dict[str, int] = field(default_factory=dict)  # "WxH" of the sensor maps -> frames
    prior_sources: dict[str, str] = field(default_factory=dict)
    deviations: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        formats = ", ".join(f"{ext} {self._count(n)}" for ext, n in self.image_formats.items())
        out = [
            f"capture {self.root}",
            f"  frames: {self.n_frames} ({self.n_train} train, {self.n_test} test), {self.width}x{self.height}",
            f"  images: {formats}",
            f"  ground-truth poses: {self._count(self.gt_poses)}",
            f"  exposure records: {self._count(self.exposures)}",
        ]
        out += [f"  {key.removesuffix('_file_path')}: {self._count(n)}" for key, n in self.maps.items()]
        sensor = ", ".join(f"{size} on {self._count(n)}" for size, n in self.sensor_depth.items())
        out.append(f"  sensor depth: {sensor or 'none'}")
        out += [f"  {kind} prior from: {source}" for kind, source in self.prior_sources.items()]
        out.append("  deviations from the capture format: " + ("none" if not self.deviations else ""))
        out += [f"    - {line}" for line in self.deviations]
        return out

    def _count(self, n: int) -> str:
        return "all frames" if n == self.n_frames else "none" if n == 0 else f"{n} of {self.n_frames} frames"


def validate_capture(root: str | Path) -> CaptureSummary:
    """Read every file of the capture at ``root``; raise CaptureError at the first violation."""
    capture = Capture.load(root)
    if not capture.train_indices:
        raise CaptureError(capture.root / TRANSFORMS, "frames[*].split", "no train frame",
                           "a capture needs training views")
    for frame in capture.frames:
        capture.image(frame.index)
        for key in frame.maps:
            arr = capture.map(frame.index, key)
            if MAP_KEYS[key] == 3:
                _check_unit(arr, frame.maps[key], f"frames[{frame.index}].{key}")
            if key == "prior_depth_file_path" and capture.prior_depth_space == "inverse":
                depth = capture.map(frame.index, "depth_file_path") if "depth_file_path" in frame.maps else None
                _check_inverse(arr, depth, frame.maps[key], f"frames[{frame.index}].{key}")
    sensor: Counter[str] = Counter()
    for frame in capture.frames:
        depth = capture.sensor_depth(frame.index)
        if depth is not None:
            sensor[f"{depth.shape[1]}x{depth.shape[0]}"] += 1
    first = capture.frames[0].intrinsics
    return CaptureSummary(
        root=capture.root,
        n_frames=len(capture),
        n_train=len(capture.train_indices),
        n_test=len(capture.test_indices),
        width=first.width,
        height=first.height,
        maps={key: sum(key in f.maps for f in capture.frames) for key in MAP_KEYS},
        gt_poses=sum(f.gt_c2w_gl is not None for f in capture.frames),
        exposures=sum(f.exposure is not None for f in capture.frames),
        image_formats=dict(Counter(f.image_path.suffix.lower() for f in capture.frames)),
        sensor_depth=dict(sensor),
        prior_sources=capture.prior_sources,
        deviations=capture.deviations,
    )


def _check_inverse(prior: np.ndarray, depth: np.ndarray | None, path: Path, where: str) -> None:
    """An inverse-depth prior [H, W] is affine in 1/z > 0 (larger = nearer). A negative value puts
    the surface behind the camera for any shift >= 0, and 0 is "no value": both are errors
    where a depth is expected, that is everywhere for a negative value and, for 0, wherever the
    frame's ground-truth depth [H, W] (if any) has one. Non-finite means no value."""
    bad = np.isfinite(prior) & (prior < 0)
    if depth is not None:
        bad |= (prior == 0) & np.isfinite(depth) & (depth > 0)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise CaptureError(path, where, f"{prior[row, col]:.4g} at pixel ({col}, {row})",
                           "prior_depth_space is 'inverse': values are affine in 1/z "
                           "and must be positive where a depth is expected")


def _check_unit(normals: np.ndarray, path: Path, where: str) -> None:
    """Normals [H, W, 3] must be unit length where present (all-zero or non-finite = no value)."""
    norm = np.linalg.norm(normals, axis=-1)
    present = np.isfinite(norm) & (norm > 0)
    bad = present & (np.abs(norm - 1.0) > UNIT_TOL)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise CaptureError(path, where, f"|n| = {norm[row, col]:.4g} at pixel ({col}, {row})",
                           "normals must be unit vectors")
