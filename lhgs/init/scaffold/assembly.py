"""The plane scaffold (LighthouseGS §3.1, docs/paper.md §1 steps 0-5): training frames in capture
order, each frame's depth prior aligned, split into planes, each plane aligned on its own to the
points gathered so far and flattened onto a fitted 3D plane, and only newly observed pixels
added; the result is voxel-downsampled.

Step 1 (one scale and shift per frame) is solved for all frames at once before the sequential
pass (lhgs.init.scaffold.global_alignment, from every overlapping pair and each frame's own planes):
fitted frame by frame against the scaffold, each frame's error becomes the next one's
reference and the scale random-walks over a sweep. The fit against the scaffold remains as a
check: a frame whose overlap disagrees with its global alignment is not refined per plane.
The scaffold lives in the device-pose frame. Its scale is searched so that the aligned frames
agree with the metric device poses (lhgs.init.scaffold.metric_scale); with ``metric_scale=False`` it is the
priors' own on the median frame (a metric prior), or with ``global_alignment.gauge =
"first_frame"`` the first training frame's prior (the paper's step 0). Frame 0's shift, and
under the frames' gauge its scale, are corrected like every other frame's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from lhgs.config import require_non_negative, require_positive
from lhgs.data.capture import TRANSFORMS, Capture, Intrinsics
from lhgs.errors import CaptureError
from lhgs.geometry.convention import backproject_zdepth
from lhgs.init.base import InitResult
from lhgs.init.scaffold.consensus import (
    Consensus,
    ConsensusConfig,
    SegmentedFrame,
    plane_consensus,
)
from lhgs.init.scaffold.depth_alignment import (
    AlignmentConfig,
    fit_l1_shift,
    fit_least_squares,
    is_singular,
)
from lhgs.init.scaffold.global_alignment import (
    FrameView,
    GlobalAlignment,
    GlobalAlignmentConfig,
    align_frames,
)
from lhgs.init.scaffold.inverse_shift import inverse_to_depth
from lhgs.init.scaffold.lifting import (
    FrameInputs,
    FrameLift,
    Matches,
    PlaneConfig,
    accepted_plane,
    lift_frame,
)
from lhgs.init.scaffold.metric_scale import MetricScaleConfig, estimate_metric_scale
from lhgs.init.scaffold.planar_shift import ShiftConfig, fit_planar_shift
from lhgs.init.scaffold.points import ScaffoldPoints
from lhgs.init.scaffold.prior_normals import facing_unit_normals
from lhgs.init.scaffold.segmentation import Segmentation, SegmentationConfig, segment_pixels, segment_planes
from lhgs.init.scaffold.warp.alignment import WarpAlignmentConfig, refine_with_warps
from lhgs.init.scaffold.warp.planarity import PlaneSamples
from lhgs.init.scaffold.zbuffer import Projection, fill_gaps, pair_with_prior, project_points
from lhgs.init.voxel import downsample_to_count
from lhgs.registry import register

# Most a frame's prior may exceed its 10th percentile by (a room spans less than two orders of
# magnitude; the margin leaves real far pixels alone, the low quantile holds while up to 90 % of
# the pixels are broken): beyond it a value is a broken pixel.
MAX_PRIOR_SPAN = 1000.0


@register("init", "plane_scaffold")
@dataclass(frozen=True)
class PlaneScaffold:
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    global_alignment: GlobalAlignmentConfig = field(default_factory=GlobalAlignmentConfig)
    planar_shift: ShiftConfig = field(default_factory=ShiftConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    consensus: ConsensusConfig = field(default_factory=ConsensusConfig)
    metric: MetricScaleConfig = field(default_factory=MetricScaleConfig)
    # True searches the one global depth scale that makes the aligned frames agree with the
    # metric device poses (lhgs.init.scaffold.metric_scale): a relative prior's scale is arbitrary
    # and the parallax is then inconsistent across every pair. False: the priors' own scale on
    # the gauge (global_alignment.gauge; right for a metric prior).
    metric_scale: bool = True
    # True refines all frames' scales and shifts jointly with a smooth warp per frame
    # (lhgs.init.scaffold.warp.alignment): one scale and shift per frame leave each frame's tilt, which
    # chained over a sweep drifts the scales by several per cent.
    warp_alignment: bool = True
    warp: WarpAlignmentConfig = field(default_factory=WarpAlignmentConfig)
    # True lifts each segment onto its multi-view consensus plane (lhgs.init.scaffold.consensus, an
    # extension of the paper's step 3: each frame's prior warp averaged over the frames that see
    # a plane) and realigns frames to those planes; False: the paper-literal per-frame planes,
    # refined against the scaffold (Eq. 2), for ablations.
    plane_consensus: bool = True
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
    # A frame whose overlap with the scaffold implies a depth scale more than this share off its
    # global alignment is not refined per plane (a collapse guard, counted as a fallback): the
    # global fit rests on all its pairs, the overlap on one strip that may hold another surface.
    max_overlap_disagreement: float = 0.1

    def validate(self) -> None:
        require_non_negative(self, "occlusion_tolerance")
        if self.target_points < 1:
            raise ValueError(f"target_points = {self.target_points}: must be >= 1")
        require_positive(self, "max_overlap_disagreement")

    def run(self, capture: Capture) -> InitResult:
        # One BLAS thread: the scaffold's matrices are small (3 x 3 to a few hundred square), and
        # on two cores a second BLAS thread spinning after each call slows the compiled
        # parallel kernels in between (a living room run 2.3 s against 1.7 s, the same output).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._run(capture)

    def _run(self, capture: Capture) -> InitResult:
        start = time.perf_counter()
        indices = capture.train_indices
        if not indices:
            raise CaptureError(capture.root / TRANSFORMS, "frames[].split", "no 'train' frame",
                               "the scaffold is built from training frames")
        _require(capture, "prior_depth_file_path", "a depth prior")
        use_planes = self.use_planes and capture.has("prior_normal_file_path")
        stats = _ScaffoldStats()
        if self.use_planes and not use_planes:
            stats.warnings.append("no normal prior in the capture: planes are skipped")
        frames = [self._prepare(capture, i, use_planes, stats) for i in indices]
        solved = self._align([f.view for f in frames], stats, capture.prior_depth_metric)
        if self.warp_alignment:
            solved = self._unwarp(capture, frames, solved)
        consensus = self._consensus(frames, solved) if use_planes and self.plane_consensus else None
        if consensus is not None:
            solved.scale, solved.shift = consensus.scale, consensus.shift
            stats.consensus_planes, stats.consensus_observations = consensus.physical_planes, consensus.observations
        points = ScaffoldPoints()
        scale, shift = 1.0, 0.0  # the last frame's alignment of its raw prior, for the fallbacks
        for k, (i, frame) in enumerate(zip(indices, frames)):
            intr, viewmat = capture.frames[i].intrinsics, capture.frames[i].viewmat
            proj = project_points(points.means(), points.normals(), viewmat, intr.K(), intr.height, intr.width,
                                  self.occlusion_tolerance)
            singular, unlinked = k > 0 and frame.singular, not solved.constrained[k]
            if singular or unlinked:
                frame.use_raw_prior()  # the fallbacks carry a raw prior's alignment over
            matches = self._matches(proj, intr, frame.prior, frame.positive, frame.normals)
            refine = True
            if singular:
                scale, shift, reason = (scale, fit_l1_shift(matches.prior, matches.depth, scale)
                                        if len(matches.prior) else shift, "singular")
            elif unlinked:
                reason = "low_overlap"  # no pair links the frame to the others: the previous alignment
            else:
                scale, shift = float(solved.scale[k]), float(solved.shift[k])
                refine = self._overlap_agrees(matches, scale, shift)
                reason = "" if refine else "inconsistent_overlap"
            if reason:
                stats.fallback_frames[str(i)] = reason
            stats.frame_indices.append(i)
            raw_scale, raw_shift = frame.raw_alignment(scale, shift)
            stats.frame_scale.append(raw_scale)
            stats.frame_shift.append(raw_shift)
            valid = frame.positive & (scale * frame.prior + shift > 0)
            normals = frame.normals if use_planes else np.zeros_like(frame.rays)
            planes = consensus.planes[k] if consensus is not None else None  # empty for frames it left out
            inputs = FrameInputs(frame.prior, valid, normals, frame.rays, matches, scale, shift, frame.labels, refine,
                                 planes)
            lift = lift_frame(inputs, self.segmentation, self.planes, self.alignment, use_planes)
            stats.add(lift)
            scale, shift = raw_scale, raw_shift
            new = self._newly_observed(lift.depth, fill_gaps(proj.depth).ravel())
            points.add(lift, new, frame.rays, viewmat, capture.image(i).reshape(-1, 3), i)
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

    def _prepare(self, capture: Capture, i: int, use_planes: bool, stats: _ScaffoldStats) -> _Frame:
        """Frame i's prior, rays, normals, plane segments and own shift estimate (planar_shift)."""
        frame = capture.frames[i]
        intr = frame.intrinsics
        reference = i == capture.train_indices[0]
        rays = backproject_zdepth(np.ones((intr.height, intr.width)), intr.K()).reshape(-1, 3)
        normals = _prior_normals(capture, i, rays) if use_planes else None
        prior = capture.prior_depth(i).astype(np.float64).ravel()
        seg = None  # the inverse conversion's segments, reused
        if capture.prior_depth_space == "inverse":
            prior, seg = self._inverse_to_depth(prior, rays, normals, reference, stats)
        positive = prior > 0
        stats.nonpositive_prior_pixels += int((~positive).sum())
        # Values far beyond the frame's own range are broken pixels (a network's overflow),
        # dropped like non-positive ones.
        if positive.any():
            plausible = prior <= MAX_PRIOR_SPAN * float(np.percentile(prior[positive], 10))
            stats.implausible_prior_pixels += int((positive & ~plausible).sum())
            positive &= plausible
            prior = np.where(plausible, prior, 0.0)
        if reference and not positive.any():
            raise CaptureError(frame.maps["prior_depth_file_path"], f"frames[{i}].prior_depth_file_path",
                               "no positive value",
                               "the first training frame links the others through their overlaps "
                               "and needs positive prior depth")
        singular = not positive.any() or is_singular(prior[positive], self.alignment.min_relative_spread)
        labels, planar = None, float("nan")
        if use_planes:
            # Segmentation is invariant to the frame's scale and nearly so to its shift: segments
            # of the raw prior serve the shift estimate and the lifting alike.
            if seg is None:
                seg = segment_planes(rays * np.where(positive, prior, 0.0)[:, None], normals, positive,
                                     self.segmentation)
                labels = seg.labels
            else:  # pixels the inverse map could not convert (0 < p <= b) leave their segment
                labels = np.where(positive, seg.labels, -1)
            stats.tiny_segments += seg.tiny_segments
            fit = fit_planar_shift(prior, labels, rays, normals, self.planar_shift)
            cfg = self.planar_shift
            if fit.trusted(cfg.min_reference_spread if reference else cfg.min_total_spread):
                planar = fit.shift
            else:
                stats.frames_without_planar_shift += 1
        view = FrameView(np.where(positive, prior, 0.0).reshape(intr.height, intr.width), intr.K(), frame.viewmat,
                         planar, bool(positive.any()))
        return _Frame(prior, positive, rays, normals, labels, view, singular, frame.viewmat)

    def _inverse_to_depth(self, prior: np.ndarray, rays: np.ndarray, normals: np.ndarray | None, reference: bool,
                          stats: _ScaffoldStats) -> tuple[np.ndarray, Segmentation | None]:
        """An inverse-space prior [P] as a depth-space one, its shift fitted in its own space
        (lhgs.init.scaffold.inverse_shift), and the segments found on the way; the rest of the
        scaffold treats it as any depth prior."""
        cfg = self.planar_shift
        found = inverse_to_depth(prior, rays, normals, self.segmentation, cfg,
                                 cfg.min_reference_spread if reference else cfg.min_total_spread)
        stats.inverse_frames_without_shift += not found.trusted
        stats.inverse_unmapped_pixels += found.invalid_pixels
        return found.depth, found.segmentation

    def _align(self, views: list[FrameView], stats: _ScaffoldStats, metric_priors: bool) -> GlobalAlignment:
        """Every frame's global scale and shift, at the metric scale when ``metric_scale``."""
        if not self.metric_scale:
            return align_frames(views, self.global_alignment)
        found = estimate_metric_scale(views, self.global_alignment, self.metric, metric_priors)
        stats.metric_scale, stats.metric_inconsistency = found.scale, found.inconsistency
        stats.metric_scale_interval = found.interval
        return found.alignment

    def _unwarp(self, capture: Capture, frames: list[_Frame], solved: GlobalAlignment) -> GlobalAlignment:
        """Every frame's prior replaced by its warp-corrected, shifted one and its pose by the
        centre-corrected one (lhgs.init.scaffold.warp.alignment): depth is then its scale times that prior
        (shift 0) for every later step."""
        times = [capture.frames[i].timestamp for i in capture.train_indices]
        segments = [seg for k, f in enumerate(frames) if solved.constrained[k]
                    for seg in self._plane_samples(k, f, solved.scale[k], solved.shift[k])]
        warped = refine_with_warps([f.view for f in frames], solved, self.global_alignment, self.warp,
                                   None if None in times else np.array(times), segments,
                                   fix_reference=not self.metric_scale and self.global_alignment.gauge == "first_frame")
        placed = np.isfinite(warped.scale)  # [F] the frames the warp alignment refined
        for k, frame in enumerate(frames):
            if placed[k]:
                frame.raw_prior = frame.prior
                frame.prior = np.where(frame.positive, warped.corrected_prior(k, frame.prior, frame.rays[:, :2]),
                                       frame.prior)
                frame.positive = frame.positive & (frame.prior > 0)
                frame.viewmat = warped.viewmat(k, frame.view.viewmat)
        return GlobalAlignment(np.where(placed, warped.scale, solved.scale), np.where(placed, 0.0, solved.shift),
                               solved.constrained, solved.pairs)

    def _plane_samples(self, k: int, frame: _Frame, scale: float, shift: float) -> list[PlaneSamples]:
        """Frame k's pixels on the planes of its segments at its alignment (every ``warp.plane_pixel_step``-th)."""
        out = []
        depth = scale * frame.prior + shift
        for _, pixels in segment_pixels(np.where(frame.positive, frame.labels, -1)):
            pixels = pixels[:: self.warp.plane_pixel_step]
            found = accepted_plane(frame.rays[pixels], frame.normals[pixels], depth[pixels], self.planes)
            if found is not None and found[1].sum() >= 10:
                pixels = pixels[found[1]]
                out.append(PlaneSamples(k, frame.prior[pixels], frame.rays[pixels, :2]))
        return out

    def _consensus(self, frames: list[_Frame], solved: GlobalAlignment) -> Consensus:
        """The multi-view planes of the frames the global alignment placed (singular frames but
        the first excluded: their scale is not theirs), and every frame's realigned scale and shift."""
        usable = solved.constrained & ~np.array([k > 0 and f.singular for k, f in enumerate(frames)])
        segmented = [SegmentedFrame(np.where(f.positive, f.prior, 0.0), f.rays, f.normals, f.labels, f.viewmat)
                     for f in frames]
        found = plane_consensus(segmented, np.where(usable, solved.scale, np.nan), solved.shift, self.consensus,
                                self.planes, self.alignment)
        found.scale, found.shift = (np.where(usable, found.scale, solved.scale),
                                    np.where(usable, found.shift, solved.shift))
        return found

    def _overlap_agrees(self, matches: Matches, scale: float, shift: float) -> bool:
        """Whether the scaffold's depths where the frame overlaps it agree with the frame's global
        alignment to ``max_overlap_disagreement`` (a robust median ratio); no overlap agrees."""
        aligned = scale * matches.prior + shift
        ok = aligned > 0
        if ok.sum() < 2:
            return True
        ratio = float(np.median(matches.depth[ok] / aligned[ok]))
        return abs(np.log(ratio)) <= np.log1p(self.max_overlap_disagreement)

    def _matches(self, proj: Projection, intr: Intrinsics, prior: np.ndarray, positive: np.ndarray,
                 normals: np.ndarray | None) -> Matches:
        """Visible points paired with the frame's prior [P] (positive where ``positive`` [P]), as
        lhgs.init.scaffold.zbuffer.pair_with_prior pairs them; with prior normals [P, 3], a plane point
        more than the plane angle tolerance off its pixel's prior normal is dropped."""
        shape = (intr.height, intr.width)
        min_normal_cos = np.cos(np.radians(self.planes.max_normal_angle_deg))
        return Matches(*pair_with_prior(proj, intr.K(), prior.reshape(shape), positive.reshape(shape), normals,
                                        self.planes.min_incidence_cos, min_normal_cos))

    def _newly_observed(self, depth: np.ndarray, covered_depth: np.ndarray) -> np.ndarray:
        """[P] pixels whose point the scaffold does not hold yet (Eq. 3's "except overlapping pixels")."""
        with np.errstate(invalid="ignore"):
            seen = covered_depth <= depth * (1.0 + self.occlusion_tolerance)
        return np.isfinite(depth) & ~seen


@dataclass
class _Frame:
    """One training frame's flattened inputs, prepared before the sequential pass."""

    prior: np.ndarray  # [P] depth prior: the raw one, or after the warp alignment its corrected one
    positive: np.ndarray  # [P] bool, prior > 0
    rays: np.ndarray  # [P, 3] camera rays with z = 1 (OpenCV axes)
    normals: np.ndarray | None  # [P, 3] unit prior normals facing the camera, None without planes
    labels: np.ndarray | None  # [P] plane segments of the raw prior, None without planes
    view: FrameView  # what the global alignment needs
    singular: bool  # too uniform a prior to separate its scale from its shift
    viewmat: np.ndarray  # [4, 4] OpenCV world-to-camera pose of the multi-view steps: the device's, or corrected
    raw_prior: np.ndarray | None = None  # [P] the prior as loaded, once ``prior`` is a corrected one

    def use_raw_prior(self) -> None:
        if self.raw_prior is not None:
            self.prior, self.positive, self.raw_prior = self.raw_prior, self.raw_prior > 0, None

    def raw_alignment(self, scale: float, shift: float) -> tuple[float, float]:
        """The raw prior's scale and shift closest (least squares over the positive pixels) to
        depth = scale * prior + shift: the alignment itself while ``prior`` is the raw one."""
        if self.raw_prior is None:
            return scale, shift
        ok = self.positive
        if ok.sum() < 2 or is_singular(self.raw_prior[ok], 1e-9):
            return scale, shift
        return fit_least_squares(self.raw_prior[ok], scale * self.prior[ok] + shift)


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
    consensus_planes: int = 0  # physical planes seen by two or more frames
    consensus_observations: int = 0  # (frame, segment) planes that took part
    nonpositive_prior_pixels: int = 0
    implausible_prior_pixels: int = 0  # above MAX_PRIOR_SPAN x the frame's 10th percentile
    frames_without_planar_shift: int = 0  # too few oblique plane pixels: the pairs place their shift
    inverse_frames_without_shift: int = 0  # inverse priors converted with b = 0 (no trusted planar fit)
    inverse_unmapped_pixels: int = 0  # inverse-prior pixels with 0 < p <= b: no depth
    metric_scale: float = 1.0  # the global depth factor found (1: the priors' scale on the gauge kept)
    metric_inconsistency: float | None = None  # its mean capped |log depth ratio| over pairs
    # (low, high): the factors the parallax cannot tell from the found one (MetricScale.interval)
    metric_scale_interval: tuple[float, float] | None = None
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
        raise CaptureError(capture.root / TRANSFORMS, f"frames[{missing[0]}].{key}", None,
                           f"missing: plane_scaffold needs {what} on every frame")


def _prior_normals(capture: Capture, i: int, rays: np.ndarray) -> np.ndarray:
    """[P, 3] unit prior normals of frame i in OpenCV camera axes, flipped to face the camera."""
    return facing_unit_normals(capture.prior_normal(i).reshape(-1, 3), rays)
