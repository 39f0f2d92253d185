"""Per-frame plane segmentation of a depth map and a normal map by mean-shift (docs/paper.md §1 step 2).

The paper clusters "the estimated depth and the normal map" without giving the feature.
Here each pixel is described by its plane parameters: the unit normal n and the plane's
distance from the camera, -n . X, with X the pixel back-projected at its aligned depth.
All pixels of one plane share these four numbers, whereas raw depth varies across a wall
and is equal on both sides of a corner, so the plane parameters separate walls that depth
alone merges. The distance is divided by the frame's median depth, which makes the
bandwidth independent of the (possibly non-metric) reference scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lhgs.config import require_positive
from lhgs.init.scaffold.mean_shift import assign_to_modes, mean_shift_modes


@dataclass(frozen=True)
class SegmentationConfig:
    # Feature scale of the unit normal: normals 0.3 apart (about 17 degrees) are one bandwidth
    # apart. Larger than the few-degree noise of a normal prior, far smaller than the 90 degrees
    # between a wall and the floor.
    normal_bandwidth: float = 0.3
    # Feature scale of the plane distance, as a share of the frame's median depth: two parallel
    # planes 10 % of the median depth apart (25 cm at 2.5 m) are one bandwidth apart.
    offset_bandwidth: float = 0.1
    # Pixels the modes are found on (Yu et al. sample 3,000); all pixels are assigned afterwards.
    samples: int = 3000
    # Mean-shift iterations (Yu et al.: 5 in training, 10 at test).
    iterations: int = 10
    # Seeds need this many samples in their bin, modes this many within one bandwidth (Yu et al.:
    # at least 3 neighbours per seed, 10 after shifting).
    min_bin_count: int = 3
    min_mode_support: int = 10
    # Pixels farther than this many bandwidths from every mode belong to no plane.
    max_assign_distance: float = 2.0
    # Segments smaller than this share of the frame's pixels are too small to fit a plane
    # reliably (0.2 %: 38 pixels at 160x120); their pixels belong to no plane.
    min_segment_fraction: float = 0.002
    # Seed of the pixel subsample, so that a scaffold is reproducible.
    seed: int = 0

    def validate(self) -> None:
        require_positive(self, "normal_bandwidth", "offset_bandwidth", "max_assign_distance")
        if self.samples < 1 or self.iterations < 0 or self.min_bin_count < 1 or self.min_mode_support < 1:
            raise ValueError("samples, min_bin_count and min_mode_support must be >= 1, iterations >= 0")
        if not 0.0 <= self.min_segment_fraction < 1.0:
            raise ValueError(f"min_segment_fraction = {self.min_segment_fraction}: must lie in [0, 1)")


@dataclass
class Segmentation:
    labels: np.ndarray  # [P] int64 plane index per pixel, -1 where a pixel lies on no plane
    tiny_segments: int  # segments dropped for being smaller than min_segment_fraction

    @property
    def count(self) -> int:
        return int(self.labels.max()) + 1 if self.labels.size else 0


def plane_features(points_cam: np.ndarray, normals_cam: np.ndarray, valid: np.ndarray,
                   cfg: SegmentationConfig) -> np.ndarray:
    """Scaled plane parameters [N, 4] (float32) of the ``valid`` [P] ones (N of them) of
    camera-frame points [P, 3] (metres) with unit normals [P, 3] that face the camera."""
    median_depth = max(float(np.median(points_cam[:, 2][valid])), 1e-12)
    features = np.empty((int(np.count_nonzero(valid)), 4), np.float32)
    _features_kernel(np.ascontiguousarray(points_cam, np.float64), np.ascontiguousarray(normals_cam, np.float64), valid,
                     cfg.normal_bandwidth, median_depth * cfg.offset_bandwidth, features)
    return features


# Compiled: numpy's masked gathers, dot product and concatenation made ten [P, 3] temporaries,
# 1.7 ms a frame at 160x120. Each feature is its float64 expression rounded once to float32, as
# numpy's ``concatenate(...).astype(float32)`` of them (tests/init/scaffold/test_init_segmentation.py).
@numba.njit(cache=True)
def _features_kernel(points, normals, valid, normal_bandwidth, offset_scale, features):
    """Writes ``features`` [N, 4]: n / normal_bandwidth and -(n . X) / offset_scale of each valid
    pixel of points [P, 3] and normals [P, 3], in pixel order."""
    k = 0
    for p in range(valid.size):
        if not valid[p]:
            continue
        offset = -(normals[p, 0] * points[p, 0] + normals[p, 1] * points[p, 1] + normals[p, 2] * points[p, 2])
        for j in range(3):
            features[k, j] = np.float32(normals[p, j] / normal_bandwidth)
        features[k, 3] = np.float32(offset / offset_scale)
        k += 1


def segment_planes(points_cam: np.ndarray, normals_cam: np.ndarray, valid: np.ndarray,
                   cfg: SegmentationConfig) -> Segmentation:
    """Plane labels [P] of a frame's pixels from camera-frame points [P, 3] (metres), unit
    normals [P, 3] facing the camera, and the mask [P] of pixels with a usable depth."""
    labels = np.full(valid.shape, -1, dtype=np.int64)
    if not valid.any():
        return Segmentation(labels, 0)
    features = plane_features(points_cam, normals_cam, valid, cfg)
    rng = np.random.default_rng(cfg.seed)
    take = min(cfg.samples, len(features))
    samples = features[rng.choice(len(features), size=take, replace=False)]
    modes = mean_shift_modes(samples, 1.0, cfg.iterations, cfg.min_bin_count, min(cfg.min_mode_support, take))
    assigned = assign_to_modes(features, modes, cfg.max_assign_distance)
    kept, tiny = _drop_tiny(assigned, len(modes), int(np.ceil(cfg.min_segment_fraction * valid.size)))
    labels[valid] = kept
    return Segmentation(labels, tiny)


def _drop_tiny(assigned: np.ndarray, n_modes: int, min_pixels: int) -> tuple[np.ndarray, int]:
    """Relabel [N] mode indices to 0..K-1 over segments of at least ``min_pixels``; the rest -1."""
    counts = np.bincount(assigned[assigned >= 0], minlength=n_modes)
    big = counts >= max(min_pixels, 1)
    remap = np.full(n_modes + 1, -1, dtype=np.int64)  # the extra slot maps label -1 to -1
    remap[:n_modes][big] = np.arange(int(big.sum()))
    tiny = int(((counts > 0) & ~big).sum())
    return remap[assigned], tiny


def segment_pixels(labels: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(label, flat pixel indices [n] in ascending order) of every label >= 0 among ``labels`` [P],
    in label order: one stable sort instead of a full-frame comparison per segment."""
    pixels = np.flatnonzero(labels >= 0)
    order = pixels[np.argsort(labels[pixels], kind="stable")]
    ordered = labels[order]
    starts = np.flatnonzero(np.diff(ordered, prepend=-1))
    ends = np.append(starts[1:], order.size)
    return [(int(ordered[a]), order[a:b]) for a, b in zip(starts, ends)]
