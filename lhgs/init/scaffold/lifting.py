"""One frame of the plane scaffold: segment planes, refine each plane's alignment, fit a 3D plane
and lift the plane's pixels onto it (docs/paper.md §1 steps 2-4, before the merge).

Arrays are flattened over the frame's pixels ([P] = H * W) so that segments are index sets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lhgs.init.median import median
from lhgs.init.scaffold.depth_alignment import AlignmentConfig, fit_l1, fit_l1_shift, is_singular
from lhgs.init.scaffold.plane_fit import Plane, fit_plane, lift_onto_plane
from lhgs.init.scaffold.segmentation import SegmentationConfig, segment_pixels, segment_planes


@dataclass(frozen=True)
class PlaneConfig:
    # A plane refits its own scale and shift only with at least this many pixels overlapping
    # the existing scaffold (matched points); fewer keep the frame's (a 2-parameter L1 fit on fewer pixels is
    # dominated by the few outliers it may hold).
    min_overlap_px: int = 20
    # The matches must span at least this share of the plane's own prior spread (std) to refit
    # its scale; a narrow strip of overlap (a wall just entering the view) fixes the scale
    # poorly and extrapolating it over the plane amplifies match errors, so only the shift is
    # refitted there.
    min_spread_ratio: float = 0.25
    # A segment is a plane when its points' RMS distance to the fitted plane is at most this
    # share of their median depth (1 %: 2.5 cm at 2.5 m; smooth prior warps stay below it, a
    # curved 60-degree patch of a 1 m sphere does not) ...
    max_rms_fraction: float = 0.01
    # ... and the median angle between its prior normals and the plane normal is at most this
    # (degrees): well above the noise of a normal prior, below the spread over a curved patch.
    max_normal_angle_deg: float = 10.0
    # Pixels whose unit ray meets the plane with |n . d| at or below this (87 degrees from the
    # normal) are skipped: the intersection depth there is ill-conditioned.
    min_incidence_cos: float = 0.05
    # A plane's own fit may move its median depth at most this share from the frame's global
    # alignment (5 %, above the few per cent a prior's warp leaves, far below a collapsed fit);
    # a larger change means the overlap holds another surface, and the frame's alignment is kept.
    max_refine_rel: float = 0.05
    # A segment's pixel is on its plane when its aligned point lies within this share of its
    # depth of the plane (and its prior normal within max_normal_angle_deg); the rest of the
    # segment (a lamp or a sofa the segmentation merged into the wall behind it) keeps its own
    # depth. 2.5 % is above what a prior's few-per-cent warp leaves about a wall's fitted plane,
    # below the 10 % and more that furniture stands off a wall at room depths.
    inlier_tolerance_rel: float = 0.025
    # ... and the segment is a plane only when at least this share of its pixels is on it:
    # below, the plane is not the segment's main surface but a part of a mixed one.
    min_inlier_share: float = 0.5
    # Least-trimmed-squares refits (each on the half of the pixels nearest the last plane): 3
    # settle on a wall with an object in front over up to about half its pixels.
    trim_iterations: int = 3
    # A pixel's prior normal must lie within this angle (degrees) of the plane normal to be on it:
    # looser than the segment's median test (max_normal_angle_deg), since single prior normals are
    # noisier than their median; tight enough to keep a ball's or a lamp's sides off a wall.
    max_pixel_normal_angle_deg: float = 30.0

    def validate(self) -> None:
        if not 0.0 <= self.min_spread_ratio <= 1.0:
            raise ValueError(f"min_spread_ratio = {self.min_spread_ratio}: must lie in [0, 1]")
        if self.min_overlap_px < 2:
            raise ValueError(f"min_overlap_px = {self.min_overlap_px}: a scale and a shift need >= 2 pixels")
        if self.max_rms_fraction <= 0 or not 0 < self.max_normal_angle_deg <= 180:
            raise ValueError("max_rms_fraction must be positive and max_normal_angle_deg in (0, 180]")
        if self.inlier_tolerance_rel <= 0 or not 0 < self.min_inlier_share <= 1 or self.trim_iterations < 0:
            raise ValueError("inlier_tolerance_rel must be positive, min_inlier_share in (0, 1], trim_iterations >= 0")
        if not 0.0 <= self.min_incidence_cos < 1.0:
            raise ValueError(f"min_incidence_cos = {self.min_incidence_cos}: must lie in [0, 1)")


@dataclass
class FrameInputs:
    """One frame's flattened inputs; depths in metres of the scaffold's reference scale."""

    prior: np.ndarray  # [P] raw depth prior
    valid: np.ndarray  # [P] bool, pixels whose frame-aligned depth is positive
    normals: np.ndarray  # [P, 3] unit prior normals, OpenCV camera axes, facing the camera
    rays: np.ndarray  # [P, 3] camera rays with z = 1 (OpenCV axes)
    matches: Matches  # the visible scaffold points, the frame's reference depths
    scale: float  # the frame's global alignment
    shift: float
    labels: np.ndarray | None = None  # [P] plane segments found beforehand (-1: none); None: segment here
    refine: bool = True  # False: every plane keeps the frame's alignment (its overlap is not trusted)
    consensus: dict[int, Plane] | None = None  # segment label -> its multi-view plane (camera axes), lifted onto as is


@dataclass
class Matches:
    """Visible scaffold points paired with the frame's prior at the pixel each falls in."""

    pixel: np.ndarray  # [M] flat pixel index
    prior: np.ndarray  # [M] the frame's prior depth at that pixel
    depth: np.ndarray  # [M] the point's surface z-depth at the pixel centre (metres)


@dataclass
class FrameLift:
    depth: np.ndarray  # [P] z-depth of each pixel's point, NaN where the pixel adds none
    normals: np.ndarray  # [P, 3] camera-frame plane normal, NaN off planes
    plane: np.ndarray  # [P] int64 plane index within the frame, -1 off planes
    planes: int = 0
    rejected_planes: int = 0
    tiny_segments: int = 0
    grazing_pixels: int = 0


def lift_frame(inp: FrameInputs, seg_cfg: SegmentationConfig, plane_cfg: PlaneConfig, align_cfg: AlignmentConfig,
               use_planes: bool) -> FrameLift:
    """Depth, normal and plane of every pixel of one frame; pixels off planes keep the frame's alignment."""
    depth = np.where(inp.valid, inp.scale * inp.prior + inp.shift, np.nan)
    lift = FrameLift(depth, np.full(inp.normals.shape, np.nan), np.full(len(depth), -1, dtype=np.int64))
    if not use_planes:
        return lift
    if inp.labels is None:
        seg = segment_planes(inp.rays * np.nan_to_num(depth)[:, None], inp.normals, inp.valid, seg_cfg)
        labels, lift.tiny_segments = seg.labels, seg.tiny_segments
    else:
        labels = np.where(inp.valid, inp.labels, -1)
    match_label = labels[inp.matches.pixel]
    for label, pixels in segment_pixels(labels):
        plane = inp.consensus.get(label) if inp.consensus else None
        if plane is None:
            scale, shift = (_plane_alignment(inp, pixels, match_label == label, plane_cfg, align_cfg)
                            if inp.refine else (inp.scale, inp.shift))
            plane_depth = scale * inp.prior[pixels] + shift
            found = accepted_plane(inp.rays[pixels], inp.normals[pixels], plane_depth, plane_cfg)
        else:
            plane_depth = depth[pixels]
            found = plane, plane_inliers(inp.rays[pixels], inp.normals[pixels], plane_depth, plane, plane_cfg)
        plane, on = found if found is not None else (None, np.zeros(pixels.size, bool))
        # off the plane: their own depth
        lift.depth[pixels[~on]] = np.where(plane_depth[~on] > 0, plane_depth[~on], np.nan)
        if plane is None:
            lift.rejected_planes += 1
            continue
        pixels = pixels[on]
        lifted = lift_onto_plane(inp.rays[pixels], plane, plane_cfg.min_incidence_cos)
        lift.grazing_pixels += int(np.isnan(lifted).sum())
        lift.depth[pixels] = lifted
        lift.normals[pixels] = plane.normal
        lift.plane[pixels] = lift.planes
        lift.planes += 1
    return lift


def _plane_alignment(inp: FrameInputs, pixels: np.ndarray, overlap: np.ndarray, plane_cfg: PlaneConfig,
                     align_cfg: AlignmentConfig) -> tuple[float, float]:
    """Scale and shift of one plane (Eq. 2): masked L1 from the frame's, on the matches [M] (bool)
    inside the plane's ``pixels``; only the shift where the matches span too little of the plane."""
    start = (inp.scale, inp.shift)
    prior, target = inp.matches.prior[overlap], inp.matches.depth[overlap]
    if _distinct_pixels(inp.matches.pixel[overlap], len(inp.prior)) < plane_cfg.min_overlap_px:
        return start
    narrow = np.std(prior) < plane_cfg.min_spread_ratio * np.std(inp.prior[pixels])
    if narrow or is_singular(prior, align_cfg.min_relative_spread):
        shifted = (inp.scale, fit_l1_shift(prior, target, inp.scale))
        return shifted if _moves_little(inp, pixels, shifted, plane_cfg.max_refine_rel) else start
    scale, shift = fit_l1(prior, target, start, align_cfg.iterations)
    return ((scale, shift) if scale > 0 and _moves_little(inp, pixels, (scale, shift), plane_cfg.max_refine_rel)
            else start)


def _distinct_pixels(pixels: np.ndarray, size: int) -> int:
    """Number of distinct values among flat pixel indices [M] of a ``size``-pixel frame: a mask
    is 10 times faster than ``np.unique``'s hash table at a plane's few thousand matches."""
    seen = np.zeros(size, bool)
    seen[pixels] = True
    return int(np.count_nonzero(seen))


def _moves_little(inp: FrameInputs, pixels: np.ndarray, fit: tuple[float, float], max_rel: float) -> bool:
    """Whether ``fit`` keeps the plane's median depth within ``max_rel`` of the frame's alignment."""
    middle = median(inp.prior[pixels])
    frame_depth = inp.scale * middle + inp.shift
    return abs(fit[0] * middle + fit[1] - frame_depth) <= max_rel * abs(frame_depth)


def accepted_plane(rays: np.ndarray, normals: np.ndarray, depth: np.ndarray,
                   cfg: PlaneConfig) -> tuple[Plane, np.ndarray] | None:
    """The main plane (camera axes) of a segment and its pixels on it [N] (bool), from its pixels'
    rays [N, 3] (z = 1) at aligned z-depths [N] (metres) and unit prior normals [N, 3]; None if the
    segment has no plane: too few pixels on one, or those on it not flat (rms) or not facing its way.

    A trimmed fit: a segment from mean-shift on depth and normals often holds, beside its wall, an
    object in front of it whose normals face the same way, and a least-squares plane through both
    fits neither. Least trimmed squares first (each refit on the half of the pixels nearest the
    last plane, which converges on the main surface while it holds over half the pixels), then
    one refit on the pixels within ``inlier_tolerance_rel`` of that plane.
    """
    points = rays * depth[:, None]
    on = depth > 0
    if on.sum() < 3:
        return None
    plane = fit_plane(points[on])
    for _ in range(cfg.trim_iterations):
        plane = fit_plane(points[_nearest_half(_relative_distances(points, depth, plane), on)])
    on = _inliers(points, normals, depth, plane, cfg)
    if on.sum() < 3:
        return None
    plane = fit_plane(points[on])
    on = _inliers(points, normals, depth, plane, cfg)
    if on.sum() < max(3, cfg.min_inlier_share * len(depth)):
        return None
    if plane.rms_m > cfg.max_rms_fraction * median(depth[on]):
        return None
    cos = np.clip(normals[on] @ plane.normal, -1.0, 1.0)
    if np.degrees(median(np.arccos(cos))) > cfg.max_normal_angle_deg:
        return None
    return plane, on


def plane_inliers(rays: np.ndarray, normals: np.ndarray, depth: np.ndarray, plane: Plane,
                  cfg: PlaneConfig) -> np.ndarray:
    """[N] bool: pixels (rays [N, 3], aligned z-depths [N] in metres, prior normals [N, 3]) whose
    point lies within ``inlier_tolerance_rel`` of its depth of ``plane`` and whose normal agrees."""
    return _inliers(rays * depth[:, None], normals, depth, plane, cfg)


def _inliers(points: np.ndarray, normals: np.ndarray, depth: np.ndarray, plane: Plane, cfg: PlaneConfig) -> np.ndarray:
    """``plane_inliers`` of camera points [N, 3] (metres) at z-depths [N]."""
    facing = normals @ plane.normal >= np.cos(np.radians(cfg.max_pixel_normal_angle_deg))
    with np.errstate(invalid="ignore"):
        return (depth > 0) & (_relative_distances(points, depth, plane) <= cfg.inlier_tolerance_rel) & facing


def _relative_distances(points: np.ndarray, depth: np.ndarray, plane: Plane) -> np.ndarray:
    """[N] distance of camera points [N, 3] to ``plane``, as a share of their z-depths [N]."""
    return np.abs(points @ plane.normal - plane.offset) / np.maximum(depth, 1e-12)


@numba.njit(cache=True)
def _nearest_half(distance, on):
    """[N] bool: the pixels ``on`` [N] whose ``distance`` [N] is at most the median of those on
    (a least-trimmed-squares step), as ``np.where(on, distance, inf) <= np.median(distance[on])``."""
    middle = median(distance[on])
    return np.where(on, distance, np.inf) <= middle
