"""Multi-view plane consensus: one plane per physical plane, fitted to every frame that sees it.

After the global alignment each frame's planes still carry that frame's own smooth prior warp
(a few per cent of depth); a region lifted onto the first frame that sees it keeps that frame's
error. Here the segments of all frames are placed in the world with their frame's alignment,
segments whose world planes agree (normal angle and mutual offset within tolerances) are joined
into one physical plane (connected components of the agreement graph: union-find), and one
robust plane is fitted to all their points, each frame weighing the same: its warp is one error,
shared by all its pixels, and the ~8 frames that see a wall average it down. Each frame can then
refit its own scale and shift to the consensus planes it sees (``realign``), which also fixes
frames whose planes are seen straight on (their own planarity does not fix their shift), and the
consensus is fitted once more from the realigned frames.

This extends the paper's step 3 (docs/paper.md §1 step 3): the paper refines each plane of the current
frame against the points gathered so far, from earlier frames; the consensus uses all frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from lhgs.init.median import median
from lhgs.init.scaffold.depth_alignment import AlignmentConfig, fit_l1, fit_l1_shift, is_singular
from lhgs.init.scaffold.lifting import PlaneConfig, accepted_plane
from lhgs.init.scaffold.plane_fit import Plane, fit_plane_huber, lift_onto_plane
from lhgs.init.scaffold.segmentation import segment_pixels


@dataclass(frozen=True)
class ConsensusConfig:
    # Two frames' segments are one physical plane when their world normals are at most this far
    # apart (degrees): above the degree or two a prior's warp tilts a plane, below the angle
    # between a wall and a slanted object face.
    max_angle_deg: float = 8.0
    # ... and each one's centroid lies within this share of its depth of the other's plane: twice
    # a prior's 3 % warp (two frames' errors), below the 10 % separating a wall from furniture
    # in front of it (the segmentation's offset bandwidth).
    max_offset_rel: float = 0.06
    # A segment takes part when its points' RMS distance to their plane is at most this share of
    # their median depth: looser than a single frame's test (PlaneConfig.max_rms_fraction), since
    # the prior's 3 % warp alone leaves 1-3 % on a wall, which the consensus averages out; the
    # prior-normal angle test still rejects curved and mixed segments.
    max_rms_fraction: float = 0.03
    # Every this-many-th pixel of a segment enters the fits: a plane has three unknowns, and a
    # quarter of a segment's pixels averages the pixel noise far below the warp, at 1/4 the cost.
    pixel_step: int = 4
    # Huber threshold of the consensus fit, as a share of the plane's median depth (1 %: 2.5 cm
    # at 2.5 m): points off by more, a frame's stronger warp or a mis-segmented edge, weigh less.
    huber_rel: float = 0.01
    # Huber IRLS steps; 5 settle the weights well below the warp.
    iterations: int = 5
    # Refit each frame's scale and shift to the consensus planes it sees, then the consensus.
    # Off by default: after the scaffold's joint warp alignment (lhgs.init.scaffold.warp.alignment) an
    # affine refit to a frame's few planes only undoes its warp correction (one frame's straight-on
    # wall leaves scale and shift degenerate; docs/benchmarks.md). Turn it on together with
    # ``PlaneScaffold.warp_alignment = False``: after the per-frame global alignment alone it helps.
    realign: bool = False
    # A realignment may move the frame's median depth at most this share (10 %, well above the
    # few per cent it corrects); a larger move means a wrong merge, and the frame keeps its own.
    max_realign_rel: float = 0.1

    def validate(self) -> None:
        if not 0 < self.max_angle_deg < 90 or min(self.max_offset_rel, self.huber_rel, self.max_rms_fraction) <= 0:
            raise ValueError("max_angle_deg must lie in (0, 90), "
                             "max_offset_rel, huber_rel and max_rms_fraction be positive")
        if self.pixel_step < 1 or self.iterations < 0 or self.max_realign_rel <= 0:
            raise ValueError("pixel_step must be >= 1, iterations >= 0, max_realign_rel positive")


@dataclass
class SegmentedFrame:
    """What the consensus needs of one frame, flattened over its pixels [P]."""

    prior: np.ndarray  # [P] raw depth prior, <= 0 where none
    rays: np.ndarray  # [P, 3] camera rays with z = 1 (OpenCV axes)
    normals: np.ndarray  # [P, 3] unit prior normals facing the camera
    labels: np.ndarray  # [P] plane segments (-1: none)
    viewmat: np.ndarray  # [4, 4] OpenCV world-to-camera device pose


@dataclass
class Consensus:
    planes: list[dict[int, Plane]]  # per frame: segment label -> its physical plane in camera axes
    scale: np.ndarray  # [F] the frames' scales after realignment (NaN: not aligned)
    shift: np.ndarray  # [F]
    physical_planes: int  # physical planes seen by at least two frames
    observations: int  # accepted (frame, segment) planes


@dataclass
class _Observation:
    frame: int
    label: int
    normal: np.ndarray  # [3] world unit normal, facing the frame's camera
    centroid: np.ndarray  # [3] world
    depth: float  # median z-depth of the segment in its frame
    points: np.ndarray  # [N, 3] world points of the sampled pixels


def plane_consensus(frames: list[SegmentedFrame], scale: np.ndarray, shift: np.ndarray, cfg: ConsensusConfig,
                    plane_cfg: PlaneConfig, align_cfg: AlignmentConfig) -> Consensus:
    """Physical planes of ``frames`` aligned by ``scale``, ``shift`` [F] (NaN: the frame takes no
    part); ``plane_cfg`` accepts a segment's plane, ``align_cfg`` sets the realignment's L1 fit."""
    scale, shift = scale.astype(np.float64), shift.astype(np.float64)
    consensus = _consensus_pass(frames, scale, shift, cfg, plane_cfg)
    if cfg.realign:
        for k, frame in enumerate(frames):
            scale[k], shift[k] = _realign(frame, consensus.planes[k], consensus.shared[k], (scale[k], shift[k]), k == 0,
                                          cfg, plane_cfg, align_cfg)
        consensus = _consensus_pass(frames, scale, shift, cfg, plane_cfg)
    multi = int(sum(1 for members in consensus.members if len({o.frame for o in members}) > 1))
    return Consensus(consensus.planes, scale, shift, multi, len(consensus.observations))


@dataclass
class _Pass:
    observations: list[_Observation]
    members: list[list[_Observation]]  # per physical plane
    planes: list[dict[int, Plane]]  # per frame
    shared: list[set[int]]  # per frame: labels whose physical plane other frames see too


def _consensus_pass(frames: list[SegmentedFrame], scale: np.ndarray, shift: np.ndarray, cfg: ConsensusConfig,
                    plane_cfg: PlaneConfig) -> _Pass:
    observations = [o for k, f in enumerate(frames) if np.isfinite(scale[k])
                    for o in _observe(k, f, scale[k], shift[k], cfg, plane_cfg)]
    component = _physical_planes(observations, cfg)
    members = [[o for o, c in zip(observations, component) if c == p]
               for p in range(int(component.max(initial=-1)) + 1)]
    planes: list[dict[int, Plane]] = [{} for _ in frames]
    shared: list[set[int]] = [set() for _ in frames]
    for group in members:
        world = _fit_world_plane(group, cfg)
        multi = len({o.frame for o in group}) > 1
        for o in group:
            planes[o.frame][o.label] = _to_camera(world, frames[o.frame].viewmat)
            if multi:
                shared[o.frame].add(o.label)
    return _Pass(observations, members, planes, shared)


def _observe(k: int, frame: SegmentedFrame, scale: float, shift: float, cfg: ConsensusConfig,
             plane_cfg: PlaneConfig) -> list[_Observation]:
    """Frame k's accepted segment planes at its alignment, in world coordinates."""
    rot, trans = frame.viewmat[:3, :3], frame.viewmat[:3, 3]
    plane_cfg = replace(plane_cfg, max_rms_fraction=cfg.max_rms_fraction)
    out = []
    for label, pixels in segment_pixels(np.where(frame.prior > 0, frame.labels, -1)):
        pixels = pixels[:: cfg.pixel_step]
        depth = scale * frame.prior[pixels] + shift
        found = accepted_plane(frame.rays[pixels], frame.normals[pixels], depth, plane_cfg)
        if found is None:
            continue
        plane, on = found
        cam = frame.rays[pixels[on]] * depth[on, None]
        world = (cam - trans) @ rot  # rot^T applied to rows
        out.append(_Observation(k, label, rot.T @ plane.normal, world.mean(0), median(depth[on]), world))
    return out


def _physical_planes(observations: list[_Observation], cfg: ConsensusConfig) -> np.ndarray:
    """[O] physical plane index of each observation: connected components of the graph joining
    observations whose normals and mutual offsets agree."""
    if not observations:
        return np.zeros(0, dtype=np.int64)
    normals = np.stack([o.normal for o in observations])  # [O, 3]
    centroids = np.stack([o.centroid for o in observations])
    depth = np.array([o.depth for o in observations])
    offsets = (normals * centroids).sum(1)  # [O] each plane's n . x
    off = np.abs(centroids @ normals.T - offsets[None, :])  # [O, O] centroid a to plane b
    agree = (normals @ normals.T >= np.cos(np.radians(cfg.max_angle_deg)))
    agree &= np.maximum(off, off.T) <= cfg.max_offset_rel * np.minimum(depth[:, None], depth[None, :])
    _, component = connected_components(coo_matrix(agree), directed=False)
    return component


def _fit_world_plane(group: list[_Observation], cfg: ConsensusConfig) -> Plane:
    """One Huber plane (world coordinates) through all the group's points, each observation
    weighing the same in total."""
    points = np.concatenate([o.points for o in group])
    weights = np.concatenate([np.full(len(o.points), 1.0 / len(o.points)) for o in group])
    huber_m = cfg.huber_rel * float(np.median([o.depth for o in group]))
    return fit_plane_huber(points, weights, huber_m, cfg.iterations)


def _to_camera(world: Plane, viewmat: np.ndarray) -> Plane:
    """A world plane in the camera axes of ``viewmat`` [4, 4], its normal facing the camera."""
    normal = viewmat[:3, :3] @ world.normal
    offset = world.offset + float(normal @ viewmat[:3, 3])
    if offset > 0:
        normal, offset = -normal, -offset
    return Plane(normal, offset, world.rms_m)


def _realign(frame: SegmentedFrame, planes: dict[int, Plane], shared: set[int], start: tuple[float, float],
             keep_scale: bool, cfg: ConsensusConfig, plane_cfg: PlaneConfig,
             align_cfg: AlignmentConfig) -> tuple[float, float]:
    """The frame's scale and shift refitted (L1) to the depths of the shared consensus planes at
    its pixels; the frame's own where it sees none, or where the fit would move it too far.
    ``keep_scale``: the shift only (the first frame, whose scale is the scaffold's, step 0)."""
    scale, shift = start
    if not np.isfinite(scale) or not shared:
        return start
    pixels = np.flatnonzero(np.isin(frame.labels, list(shared)) & (frame.prior > 0))[:: cfg.pixel_step]
    target = np.full(len(pixels), np.nan)
    for label in shared:
        on = frame.labels[pixels] == label
        target[on] = lift_onto_plane(frame.rays[pixels[on]], planes[label], plane_cfg.min_incidence_cos)
    ok = np.isfinite(target)
    if ok.sum() < 3:
        return start
    prior, target = frame.prior[pixels[ok]], target[ok]
    if keep_scale or is_singular(prior, align_cfg.min_relative_spread):
        fit = (scale, fit_l1_shift(prior, target, scale))
    else:
        fit = fit_l1(prior, target, start, align_cfg.iterations)
    median = float(np.median(frame.prior[frame.prior > 0]))
    before, after = scale * median + shift, fit[0] * median + fit[1]
    return fit if fit[0] > 0 and abs(after - before) <= cfg.max_realign_rel * abs(before) else start
