"""Global multi-frame alignment of per-frame depth priors: one scale alpha_t and one shift beta_t
per frame, solved jointly from every overlapping frame pair with the device poses.

A pixel u of frame i with depth z_i = alpha_i (D_i(u) + b_i) lands, through the relative pose
(R, t) of frame j, at the depth z = q(u) z_i + t_z in frame j, with q(u) = (R r_i(u))_z; it
must agree with frame j's own depth there, alpha_j (D_j(u_j) + b_j). Each co-visible pixel
gives one residual, the log of the ratio of the two depths:

    log(q alpha_i (D_i + b_i) + t_z) - log(alpha_j (D_j + b_j)),

taken over all pairs of overlapping frames (the loop closure of a full turn included). Each
pair's median ratio gives one equation in the log scales, solved by linear least squares; the
pairs' pixels share one smooth prior warp, so a pair is one measurement, not thousands. The pairs
fix the scales only relative to each other. The gauge that fixes them all (``gauge``): by default
the median frame's scale is the reference scale, so that no single frame's prior decides the
scaffold's scale (a metric prior is then metric on the frames' median, whatever one frame's bend);
``first_frame`` holds alpha_0 instead, the paper's step 0 (docs/paper.md §1), for ablations. Log ratios are scale-free:
depth residuals instead would shrink with every alpha but the fixed one and pull the solution
towards zero. Per-frame errors no longer add up frame after frame as in a chain of two-frame fits.
The shifts b_t come from each frame's own planes (lhgs.init.scaffold.planar_shift): pairs fix them
only relative to each other, not a shift common to all frames. The scale of all frames together is
observable only weakly, through the metric translations, hence the gauge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from lhgs.init.scaffold.pair_samples import PairRatios, PairSamples

GAUGES = ("frames", "first_frame")


@dataclass(frozen=True)
class GlobalAlignmentConfig:
    # Every this-many-th pixel along rows and columns of frame i enters a pair's equations:
    # 4 leaves 1,200 pixels per pair at 160x120, far more than four unknowns need, at 1/16 of the cost.
    pixel_stride: int = 4
    # Pairs whose view axes are at most this many horizontal fields of view apart are tried;
    # beyond one field of view two frames share no pixel.
    max_pair_angle_fov: float = 0.8
    # A pair counts when at least this share of frame i's sampled pixels is co-visible and
    # consistent: a thinner strip of overlap holds a few occlusion edges and little else.
    min_pair_fraction: float = 0.05
    # Depth-consistency gates of the successive passes (relative depth difference): the first
    # pass starts from a crude guess (priors of unrelated scale), later ones from the solution.
    gates_rel: tuple[float, ...] = (10.0, 0.1, 0.05)
    # What the reference scale fixes (GAUGES): ``frames``, the median of all linked frames' log
    # scales; ``first_frame``, frame 0's scale (the paper's step 0), whose bent or mis-scaled
    # prior then sets every frame's depth (docs/decisions.md, "Scale done right").
    gauge: str = "frames"

    def validate(self) -> None:
        if self.pixel_stride < 1 or not self.gates_rel:
            raise ValueError("pixel_stride must be >= 1 and gates_rel non-empty")
        if self.gauge not in GAUGES:
            raise ValueError(f"gauge = {self.gauge!r}: choose one of {', '.join(GAUGES)}")
        if self.max_pair_angle_fov <= 0 or not 0 <= self.min_pair_fraction < 1:
            raise ValueError("max_pair_angle_fov must be positive, min_pair_fraction in [0, 1)")


@dataclass
class FrameView:
    """What the alignment needs of one frame."""

    prior: np.ndarray  # [H, W] raw depth prior (prior units), <= 0 where none
    K: np.ndarray  # [3, 3]
    viewmat: np.ndarray  # [4, 4] OpenCV world-to-camera device pose (metres)
    planar_shift: float  # the frame's own shift estimate b (prior units), NaN: none
    usable: bool = True  # False: a prior that cannot take part (singular, no positive value)


@dataclass
class GlobalAlignment:
    scale: np.ndarray  # [F] alpha_t, depth = alpha_t * prior + beta_t (metres of the reference scale)
    shift: np.ndarray  # [F] beta_t
    constrained: np.ndarray  # [F] bool: linked to frame 0 (and so to each other) by overlapping pairs; others are NaN
    pairs: int  # pairs that entered the final solve


def align_frames(views: list[FrameView], cfg: GlobalAlignmentConfig, reference_scale: float = 1.0,
                 samples: PairSamples | None = None) -> GlobalAlignment:
    """Per-frame scale and shift of ``views`` (capture order), the gauge (``cfg.gauge``) at
    ``reference_scale`` (1: the priors' own scale; lhgs.init.scaffold.metric_scale searches it).
    ``samples``: ``pair_samples(views, cfg)``, passed in by callers that align many times."""
    count = len(views)
    samples = pair_samples(views, cfg) if samples is None else samples
    medians = samples.prior_median
    # start: similar depth in every view, the gauge's depth at the reference scale
    log_scale = np.log(reference_scale * gauge_depth(medians, cfg.gauge) / medians)
    # Shifts: each frame's own planarity estimate (none: no shift); pairs fix shifts only
    # relative to each other, not one common to all frames.
    shift = np.nan_to_num(np.array([v.planar_shift for v in views]))
    constrained = np.zeros(count, bool)
    constrained[0] = True
    pairs = 0
    for gate in cfg.gates_rel:
        scale = np.exp(log_scale)
        ratios = samples.ratios(scale, scale * shift, gate, cfg.min_pair_fraction)
        constrained = linked_to_first(count, samples.i, samples.j, ratios.kept)
        pairs = int((ratios.kept & constrained[samples.i]).sum())  # a kept pair's frames are linked together
        if pairs == 0:
            break
        log_scale = _solve_log_scales(samples.i, samples.j, ratios, count, constrained, log_scale)
        if cfg.gauge == "frames":  # the solve held frame 0; the gauge moves all linked frames alike
            log_scale[constrained] += np.log(reference_scale) - np.median(log_scale[constrained])
    scale = np.where(constrained, np.exp(log_scale), np.nan)
    return GlobalAlignment(scale, np.where(constrained, scale * shift, np.nan), constrained, pairs)


def gauge_depth(medians: np.ndarray, gauge: str) -> float:
    """The gauge's median prior (prior units) of the frames' median priors [F] (NaN: none)."""
    return float(medians[0] if gauge == "first_frame" else np.exp(np.nanmedian(np.log(medians))))


def pair_samples(views: list[FrameView], cfg: GlobalAlignmentConfig) -> PairSamples:
    """The pixel samples of every candidate pair of usable frames."""
    candidates = [(i, j) for i, j in candidate_pairs(views, cfg.max_pair_angle_fov)
                  if views[i].usable and views[j].usable]
    return PairSamples(views, candidates, cfg.pixel_stride)


def candidate_pairs(views: list[FrameView], max_angle_fov: float) -> list[tuple[int, int]]:
    """Frame pairs (i < j) whose optical axes are within ``max_angle_fov`` horizontal fields of view."""
    axes = np.stack([v.viewmat[2, :3] for v in views])  # camera z axes in world coordinates
    fov = 2.0 * np.arctan(0.5 * views[0].prior.shape[1] / views[0].K[0, 0])
    cos = np.clip(axes @ axes.T, -1.0, 1.0)
    i, j = np.nonzero(np.triu(np.arccos(cos) <= max_angle_fov * fov, k=1))
    return list(zip(i.tolist(), j.tolist()))


def linked_to_first(count: int, pair_i: np.ndarray, pair_j: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """[F] bool: frames connected to frame 0 through the pairs (pair_i, pair_j) [P] marked ``kept`` [P]."""
    i, j = pair_i[kept], pair_j[kept]
    graph = coo_matrix((np.ones(i.size), (i, j)), shape=(count, count))
    _, component = connected_components(graph, directed=False)
    return component == component[0]


def _solve_log_scales(pair_i: np.ndarray, pair_j: np.ndarray, ratios: PairRatios, count: int, constrained: np.ndarray,
                      log_scale: np.ndarray) -> np.ndarray:
    """Log scales [F] from each pair's median log depth ratio at the current scales and shifts:
    the linear least squares over log alpha (log alpha_0 kept) of  log alpha_j - log alpha_i = median ratio."""
    used = np.flatnonzero(ratios.kept & constrained[pair_i] & constrained[pair_j])
    fi, fj = pair_i[used], pair_j[used]
    median = ratios.medians()[used]
    target = median - log_scale[fi] + log_scale[fj]  # the ratio without the current scales
    free = np.flatnonzero(constrained)[1:]
    column = np.full(count, -1)
    column[free] = np.arange(free.size)
    design = np.zeros((used.size, free.size))
    for frame, sign in ((fj, 1.0), (fi, -1.0)):
        known = column[frame] < 0
        np.add.at(design, (np.flatnonzero(~known), column[frame[~known]]), sign)
        target[known & (frame == 0)] -= sign * log_scale[0]  # the fixed reference moves to the known side
    out = log_scale.copy()
    out[free] = np.linalg.lstsq(design, target, rcond=None)[0]
    return out
