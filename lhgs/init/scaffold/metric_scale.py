"""The metric scale of the scaffold from the lighthouse parallax.

With a relative depth prior, the priors fix the scaffold's scale (on the gauge of the global
alignment: the median frame, or frame 0 as in docs/paper.md §1 step 0) only up to an unknown
factor, while the device poses are metric. At a wrong global depth scale
s the metric camera offsets (0.2-0.3 m of the sweep's radius) are too large or too small for the
scene, and every overlapping pair sees a parallax inconsistency of about (1 - s_true / s) times
its baseline over the depth; it varies across the image, so no per-frame scale or shift absorbs
it. The scale is found as the reference scale (the gauge's) whose global alignment
(lhgs.init.scaffold.global_alignment, re-solved at every candidate) leaves the smallest robust multi-view
depth inconsistency: a profile search over one parameter, a coarse grid in log scale and then a
golden-section refinement around its best point. The grid is centred on a nominal indoor depth,
not on the priors' units, so that the same capture with its priors in other units gives the same
scaffold; only priors declared metric (LiDAR, a metric network) keep their own scale, and only
where the parallax cannot tell it from the best one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lhgs.init.scaffold.global_alignment import (
    FrameView,
    GlobalAlignment,
    GlobalAlignmentConfig,
    align_frames,
    gauge_depth,
    pair_samples,
)
from lhgs.init.scaffold.pair_samples import PairSamples

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class MetricScaleConfig:
    # The search's centre: the median frame's median depth (metres) it starts from, a room seen
    # from its middle (indoor captures look at walls 1-4 m away). The search never starts from
    # the priors' own scale: a relative network's units are arbitrary, and the found scale must
    # not depend on them.
    nominal_median_depth_m: float = 2.0
    # Searched range of the global depth scale about that centre: median depths of 0.4-10 m,
    # every room from a closet to a hall; beyond it the parallax is many pixels off.
    min_scale: float = 0.2
    max_scale: float = 5.0
    # Coarse log-spaced grid over the range: 9 points are steps of a factor 1.5, enough to
    # bracket the one minimum of the profile (it is smooth and shallow, see docs/decisions.md).
    grid_points: int = 9
    # Golden-section steps inside the two grid steps around the best grid point: 10 shrink the
    # bracket (a factor 2.25) to 1 % of it, below the 5-10 % the parallax can resolve.
    refine_steps: int = 10
    # Pixel stride of the pairs' samples while searching (the alignment at the found scale uses
    # the global alignment's own): 4, the alignment's, keeps the found scales; 8 (a quarter of
    # the cost) moved studio's by 6 % (docs/benchmarks.md), too coarse for the shallow profile.
    search_pixel_stride: int = 4
    # A pixel's |log depth ratio| counts at most this much: beyond 10 % it is an occlusion or
    # another surface, not a scale error, and must not steer the search.
    residual_cap: float = 0.1
    # Relative depth gate of the pairs' pixels: co-visibility only, so that the pixel set does
    # not shrink with the inconsistency the search measures.
    covisibility_gate_rel: float = 10.0
    # Scales whose inconsistency lies within this of the best one (mean |log ratio|, 0.1 % of
    # depth) are ones the parallax cannot tell apart (MetricScale.interval), and metric priors
    # inside it keep their own: pairs that see one plane each absorb any scale into their
    # per-frame scales (flat to the sampling noise of about 1e-4 on the exact box room), and a
    # flat profile's minimum is noise. Real scenes vary by 1e-2 over the range.
    min_gain: float = 1e-3
    # A global depth factor to use instead of searching (the gauge's prior times it is metric),
    # for studies of what the scale error costs; None searches.
    fixed: float | None = None

    def validate(self) -> None:
        if not self.nominal_median_depth_m > 0:
            raise ValueError(f"nominal_median_depth_m = {self.nominal_median_depth_m}: must be positive")
        if not 0 < self.min_scale < self.max_scale:
            raise ValueError(f"scale range ({self.min_scale}, {self.max_scale}): need 0 < min_scale < max_scale")
        if self.grid_points < 3 or self.refine_steps < 0 or self.search_pixel_stride < 1:
            raise ValueError("grid_points must be >= 3, refine_steps >= 0 and search_pixel_stride >= 1")
        if self.residual_cap <= 0 or self.covisibility_gate_rel <= 0 or self.min_gain < 0:
            raise ValueError("residual_cap and covisibility_gate_rel must be positive, min_gain >= 0")
        if self.fixed is not None and not self.fixed > 0:
            raise ValueError(f"fixed = {self.fixed}: a depth factor must be positive")


@dataclass
class MetricScale:
    scale: float  # the global depth factor found (1: the priors' own kept, metric or unobservable)
    alignment: GlobalAlignment  # the global alignment at that scale
    inconsistency: float  # mean capped |log depth ratio| over the pairs at that scale
    pairs: int  # the frame pairs the inconsistency is taken over
    # The searched scales whose inconsistency lies within min_gain of the best (low, high): how
    # far the parallax pins the scale at all; None without a search.
    interval: tuple[float, float] | None = None


def estimate_metric_scale(views: list[FrameView], align_cfg: GlobalAlignmentConfig, cfg: MetricScaleConfig,
                          metric_priors: bool = False) -> MetricScale:
    """The reference scale of ``views`` (capture order) that best agrees with the metric poses.
    ``metric_priors``: the priors are metres (Capture.prior_depth_metric), kept unless the
    parallax prefers another scale by more than ``min_gain``; otherwise their units say nothing."""
    if cfg.fixed is not None:
        return MetricScale(cfg.fixed, align_frames(views, align_cfg, cfg.fixed), float("nan"), 0)
    # The pairs' pixels and rays do not depend on the scale: sampled once for every candidate.
    search_cfg = replace(align_cfg, pixel_stride=cfg.search_pixel_stride)
    samples = pair_samples(views, search_cfg)
    # The priors' scale that puts the gauge's median depth at the nominal one: the centre.
    centre = float(np.log(cfg.nominal_median_depth_m / gauge_depth(samples.prior_median, align_cfg.gauge)))
    start = align_frames(views, search_cfg, float(np.exp(centre)), samples)
    # One fixed pair set, those consistent at the centre: a pair lost or gained at another
    # scale would make the profile jump.
    at_start = samples.ratios(start.scale, start.shift, align_cfg.gates_rel[-1], align_cfg.min_pair_fraction)
    pairs = at_start.kept & start.constrained[samples.i] & start.constrained[samples.j]  # [P]
    if not pairs.any():
        return MetricScale(1.0, align_frames(views, align_cfg), float("nan"), 0)
    solved: dict[float, tuple[GlobalAlignment, float]] = {}  # log scale -> (alignment, inconsistency)

    def profile(log_s: float) -> float:
        if log_s not in solved:
            alignment = align_frames(views, search_cfg, float(np.exp(log_s)), samples)
            solved[log_s] = alignment, _inconsistency(samples, pairs, alignment, search_cfg, cfg)
        return solved[log_s][1]

    grid = centre + np.linspace(np.log(cfg.min_scale), np.log(cfg.max_scale), cfg.grid_points)
    best = int(np.argmin([profile(v) for v in grid]))
    low, high = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    log_s = _golden_section(profile, low, high, cfg.refine_steps)
    log_s = min([log_s, grid[best]], key=profile)  # the refinement never ends worse than the grid
    value = solved[log_s][1]
    flat = [v for v, (_, inconsistency) in solved.items() if inconsistency - value < cfg.min_gain]
    interval = float(np.exp(min(flat))), float(np.exp(max(flat)))
    if metric_priors and profile(0.0) - value < cfg.min_gain:
        log_s, value = 0.0, profile(0.0)  # metric priors the parallax cannot improve on: their scale stands
    # On the alignment's own samples the search's solution at a scale is the alignment.
    alignment = solved[log_s][0] if search_cfg == align_cfg else align_frames(views, align_cfg, float(np.exp(log_s)))
    return MetricScale(float(np.exp(log_s)), alignment, value, int(pairs.sum()), interval)


def _inconsistency(samples: PairSamples, pairs: np.ndarray, solved: GlobalAlignment, align_cfg: GlobalAlignmentConfig,
                   cfg: MetricScaleConfig) -> float:
    """Mean over the pairs marked in ``pairs`` [P] of the pair's mean capped |log depth ratio|
    under ``solved``; a pair left without co-visible pixels (or a frame left unlinked) counts as
    fully inconsistent."""
    ratios = samples.ratios(solved.scale, solved.shift, cfg.covisibility_gate_rel, align_cfg.min_pair_fraction)
    return float(np.mean(ratios.capped_means(cfg.residual_cap)[pairs]))


def _golden_section(f, low: float, high: float, steps: int) -> float:
    """The minimiser of a unimodal ``f`` on [low, high] to within (0.618 ** steps) of the bracket."""
    a, b = low + (1 - _GOLDEN) * (high - low), low + _GOLDEN * (high - low)
    for _ in range(steps):
        if f(a) <= f(b):
            high, b = b, a
            a = low + (1 - _GOLDEN) * (high - low)
        else:
            low, a = a, b
            b = low + _GOLDEN * (high - low)
    return a if f(a) <= f(b) else b
