"""The plane scaffold (LighthouseGS §3.1, PAPER_FACTS §1 steps 0-5): training frames in capture
order, each frame's depth prior aligned to the points gathered so far, split into planes, each
plane aligned on its own and flattened onto a fitted 3D plane, and only newly observed pixels
added; the result is voxel-downsampled.

The scaffold lives in the device-pose frame; its scale is the first training frame's prior,
taken as is (step 0).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from lhgs.data.capture import TRANSFORMS, Capture, Intrinsics
from lhgs.errors import CaptureError
from lhgs.geometry.convention import backproject_zdepth, normals_gl_to_cv
from lhgs.init.base import InitResult, PointCloud
from lhgs.init.depth_alignment import AlignmentConfig, fit_l1, fit_l1_shift, fit_least_squares, is_singular
from lhgs.init.plane_lifting import FrameInputs, FrameLift, Matches, PlaneConfig, lift_frame
from lhgs.init.plane_segmentation import SegmentationConfig
from lhgs.init.scaffold_points import ScaffoldPoints
from lhgs.init.voxel import downsample_to_count
from lhgs.init.zbuffer import Projection, centre_depths, fill_gaps, project_points, sample_bilinear
from lhgs.registry import register


@register("init", "plane_scaffold")
@dataclass(frozen=True)
class PlaneScaffold:
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    # False skips segmentation and plane fitting: per-frame aligned depth only (the
    # "w/o plane scaffold" ablation).
    use_planes: bool = True
    # A pixel counts as already observed when the scaffold holds a point in it no farther than
    # (1 + this) times the pixel's own depth; a point clearly behind it is occluded by a newly
    # seen surface, which is added. 5 % exceeds the alignment error of a good prior.
    occlusion_tolerance: float = 0.05
    # Points after voxel downsampling: 100k covers a 75 m^2 room at about 2.7 cm spacing, finer
    # than the 5 cm completeness radius and within what a CPU renderer trains on.
    target_points: int = 100_000

    def validate(self) -> None:
        if self.occlusion_tolerance < 0:
            raise ValueError(f"occlusion_tolerance = {self.occlusion_tolerance}: must be >= 0")
        if self.target_points < 1:
            raise ValueError(f"target_points = {self.target_points}: must be >= 1")

    def run(self, capture: Capture) -> InitResult:
        start = time.perf_counter()
        indices = capture.train_indices
        if not indices:
            raise CaptureError(capture.root / TRANSFORMS, "frames[].split", "no 'train' frame", "the scaffold is built from training frames")
        _require(capture, "prior_depth_file_path", "a depth prior")
        use_planes = self.use_planes and capture.has("prior_normal_file_path")
        stats = _ScaffoldStats()
        if self.use_planes and not use_planes:
            stats.warnings.append("no normal prior in the capture: planes are skipped")
        points = ScaffoldPoints()
        scale, shift = 1.0, 0.0
        for k, i in enumerate(indices):
            frame = capture.frames[i]
            prior = capture.prior_depth(i).astype(np.float64).ravel()
            positive = prior > 0
            stats.nonpositive_prior_pixels += int((~positive).sum())
            if k == 0 and not positive.any():
                raise CaptureError(frame.maps["prior_depth_file_path"], f"frames[{i}].prior_depth_file_path", "no positive value", "the first training frame sets the scaffold's scale and needs positive prior depth")
            intr, viewmat = frame.intrinsics, frame.viewmat
            rays = backproject_zdepth(np.ones((intr.height, intr.width)), intr.K()).reshape(-1, 3)
            normals = _prior_normals(capture, i, rays) if use_planes else None
            proj = project_points(points.means(), points.normals(), viewmat, intr.K(), intr.height, intr.width, self.occlusion_tolerance)
            matches = self._matches(proj, intr, prior, positive, normals)
            if k > 0:
                scale, shift, reason = self._frame_alignment(matches, int(positive.sum()), (scale, shift))
                if reason:
                    stats.fallback_frames[str(i)] = reason
            stats.frame_indices.append(i)
            stats.frame_scale.append(scale)
            stats.frame_shift.append(shift)
            valid = positive & (scale * prior + shift > 0)
            inputs = FrameInputs(prior, valid, normals if use_planes else np.zeros_like(rays), rays, matches, scale, shift)
            lift = lift_frame(inputs, self.segmentation, self.planes, self.alignment, use_planes)
            stats.add(lift)
            new = self._newly_observed(lift.depth, fill_gaps(proj.depth).ravel())
            points.add(lift, new, rays, viewmat, capture.image(i).reshape(-1, 3), i)
        cloud = points.cloud()
        stats.points_before_downsample = len(cloud)
        keep, voxel_m = downsample_to_count(cloud.means, self.target_points)
        cloud = cloud.subset(keep) if voxel_m is not None else cloud
        stats.voxel_size_m = voxel_m
        if use_planes and stats.planes == 0:
            stats.warnings.append("no segment passed the plane test: the scaffold is per-frame aligned depth only")
        stats.mode = "planes" if stats.planes > 0 else "per_frame_alignment"
        stats.time_s = time.perf_counter() - start
        return InitResult(cloud, None, stats.as_dict(len(cloud)))

    def _frame_alignment(self, matches: Matches, positive_px: int, previous: tuple[float, float]) -> tuple[float, float, str]:
        """Global scale and shift of a frame (step 1) and why it fell back to ``previous`` ("" if it
        did not). A singular or failed fit keeps the previous scale and fits the shift only: per-frame
        priors have unrelated scales, but a frame too flat to fix its scale varies too little in
        depth for a wrong scale to matter much."""
        if len(matches.prior) < max(self.alignment.min_overlap_fraction * positive_px, 2):
            return (*previous, "low_overlap")
        p, t = matches.prior, matches.depth
        if is_singular(p, self.alignment.min_relative_spread):
            return previous[0], fit_l1_shift(p, t, previous[0]), "singular"
        scale, shift = fit_l1(p, t, fit_least_squares(p, t), self.alignment.iterations)
        if scale <= 0:  # larger prior means farther: a non-positive scale is a failed fit
            return previous[0], fit_l1_shift(p, t, previous[0]), "nonpositive_scale"
        return scale, shift, ""

    def _matches(self, proj: Projection, intr: Intrinsics, prior: np.ndarray, positive: np.ndarray, normals: np.ndarray | None) -> Matches:
        """Visible points paired with the frame's prior [P] (positive where ``positive`` [P]).

        A point on a plane pairs its tangent-plane depth at its pixel's centre with the prior
        there; any other point pairs its own depth with the prior interpolated at its sub-pixel
        position. With prior normals [P, 3], a plane point whose normal is more than the plane
        angle tolerance off its pixel's prior normal is dropped: it lies on another surface than
        the pixel (across a corner or an occlusion edge).
        """
        centre = centre_depths(proj, intr.K(), intr.width, self.planes.min_incidence_cos)
        on_plane = np.isfinite(centre)
        shape = (intr.height, intr.width)
        interpolated, ok = sample_bilinear(prior.reshape(shape), positive.reshape(shape), proj.uv)
        paired_prior = np.where(on_plane, prior[proj.pixel], interpolated)
        ok = np.where(on_plane, positive[proj.pixel], ok)
        if normals is not None:
            cos = (proj.normals * normals[proj.pixel]).sum(1)
            ok &= ~(on_plane & (cos < np.cos(np.radians(self.planes.max_normal_angle_deg))))
        depth = np.where(on_plane, centre, proj.cam[:, 2])
        return Matches(proj.pixel[ok], paired_prior[ok], depth[ok])

    def _newly_observed(self, depth: np.ndarray, covered_depth: np.ndarray) -> np.ndarray:
        """[P] pixels whose point the scaffold does not hold yet (Eq. 3's "except overlapping pixels")."""
        with np.errstate(invalid="ignore"):
            seen = covered_depth <= depth * (1.0 + self.occlusion_tolerance)
        return np.isfinite(depth) & ~seen


@dataclass
class _ScaffoldStats:
    frame_indices: list[int] = field(default_factory=list)
    frame_scale: list[float] = field(default_factory=list)
    frame_shift: list[float] = field(default_factory=list)
    fallback_frames: dict[str, str] = field(default_factory=dict)  # frame index -> reason
    planes: int = 0
    rejected_planes: int = 0
    tiny_segments: int = 0
    grazing_pixels: int = 0
    nonpositive_prior_pixels: int = 0
    points_before_downsample: int = 0
    voxel_size_m: float | None = None
    mode: str = "planes"
    warnings: list[str] = field(default_factory=list)
    time_s: float = 0.0

    def add(self, lift: FrameLift) -> None:
        self.planes += lift.planes
        self.rejected_planes += lift.rejected_planes
        self.tiny_segments += lift.tiny_segments
        self.grazing_pixels += lift.grazing_pixels

    def as_dict(self, count: int) -> dict:
        return {"points": count, "fallback_count": len(self.fallback_frames), **vars(self)}


def _require(capture: Capture, key: str, what: str) -> None:
    missing = [f.index for f in capture.frames if key not in f.maps]
    if missing:
        raise CaptureError(capture.root / TRANSFORMS, f"frames[{missing[0]}].{key}", None, f"missing: plane_scaffold needs {what} on every frame")


def _prior_normals(capture: Capture, i: int, rays: np.ndarray) -> np.ndarray:
    """[P, 3] unit prior normals of frame i in OpenCV camera axes, flipped to face the camera."""
    normals = normals_gl_to_cv(capture.prior_normal(i).astype(np.float64).reshape(-1, 3))
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    away = (normals * rays).sum(1) > 0
    normals[away] *= -1.0
    return normals
