"""Joint refinement of every frame's depth alignment, with a smooth per-frame warp and a
correction of the device camera centres.

The global alignment (lhgs.init.scaffold.global_alignment) gives each frame one scale and takes its shift
from the frame's own planes. Here every frame's depth is

    z_t(u) = alpha_t * exp(c_t(u)) * (D_t(u) + b_t),

with c_t a smooth warp (lhgs.init.scaffold.warp.field), and its camera centre is the device's plus a
correction d_t (metres, world axes). All frames' log alpha_t, b_t, d_t and warp nodes are solved
together from every pixel sample of every overlapping pair (lhgs.init.scaffold.pair_samples): the log
depth ratio of a pixel of frame i carried into frame j against frame j's depth there, robust
(Huber), each pair weighing the same; and from the flatness of each frame's planes
(lhgs.init.scaffold.warp.planarity). Why each part:

- the warp: one scale per frame leaves each frame's left-to-right tilt, and chained over the
  overlaps of a sweep the tilts add up to a drift of the scales by several per cent;
- the centres: device positions drift by centimetres over a sweep (about 2 cm/s for ARKit),
  as much as the lighthouse baseline's parallax. A correction moves a sample's depth along
  frame j's axis (exactly) and where it lands (to first order, by frame j's prior gradient);
- the flatness: a warp that every frame shares as a function of the viewing direction is
  consistent in every overlap, but it bends walls;
- the priors: the shifts about each frame's planar estimate (freed, they trade against the
  warps; a frame whose pairs contradict its estimate is released after the first round, and a
  frame without one, its planes seen nearly straight on, is free from the start), the
  warps small and smooth, the centre corrections a random walk in time from frame
  0's, and the frames' mean depth at the start's (the metric scale search's), which the pairs see
  only through the small parallax.

Levenberg-Marquardt on fixed samples, the samples re-projected between rounds. Rotation drift
(a degree over a sweep) is not corrected. docs/decisions.md has the measurements behind each choice.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from lhgs.config import require_positive
from lhgs.init.scaffold.global_alignment import (
    FrameView,
    GlobalAlignment,
    GlobalAlignmentConfig,
    pair_samples,
)
from lhgs.init.scaffold.warp.field import WarpGrid
from lhgs.init.scaffold.warp.pairs import PairGeometry, PairTerm
from lhgs.init.scaffold.warp.planarity import Planarity, PlaneSamples
from lhgs.init.scaffold.warp.unknowns import CENTRE, HEAD, LOG_SCALE, SHIFT


@dataclass(frozen=True)
class WarpAlignmentConfig:
    # Warp nodes across and down the image: 4 x 3 follow a warp of up to a cycle per image width
    # (the generator's; a monocular network's error is smoother still) with 12 unknowns a frame.
    nodes_x: int = 4
    nodes_y: int = 3
    # Pixel stride of the pair samples: 10 leaves about 190 samples per pair at 160x120, ample
    # for 17 unknowns a frame; 8 and 12 give the same accuracy on the five synthetic rooms
    # (docs/benchmarks.md), at 1.6x and 0.7x the cost.
    pixel_stride: int = 10
    # Relative depth gate of the samples (5 %, the global alignment's last).
    gate_rel: float = 0.05
    # Samples land only where frame j's inverse prior is affine over a pixel to this share
    # (PairSamples.rows): off edges and creases, where interpolation mixes two surfaces and a
    # few samples would bend the warps. 1 % is above the second difference the prior's noise
    # leaves after its edge smear (about 0.4 %), below a crease's at these resolutions (with 2 %
    # the exact box room's corners already bend its planes by 2 mm).
    crease_rel: float = 0.01
    # Expected residual of a consistent sample (log depth ratio): the prior's pixel noise (0.5 %)
    # of both frames. Also the Huber threshold: beyond it a sample is an occlusion or an edge.
    residual_sigma: float = 0.007
    # Independent samples a pair counts for: its pixels share the frames' smooth errors, so a
    # pair of 300 samples is worth far fewer; 30 lets a pair weigh like a few plane fits.
    samples_per_pair: float = 30.0
    # Prior std of a warp node (log factor): the few-per-cent warp of a monocular prior.
    warp_sigma: float = 0.03
    # Prior std of the log factor difference of neighbouring nodes: smooth across the image.
    warp_step_sigma: float = 0.02
    # Prior std of a frame's shift about its planar estimate, as a share of its median prior.
    # Small: freed, the shifts trade against the warps and scales (measured, docs/decisions.md).
    shift_sigma_rel: float = 1e-4
    # A frame's shift is released (its prior dropped) after the first round when the pairs
    # contradict its planar estimate: the shift they prefer, with the frame's other unknowns
    # re-solved and every other frame held, lies more than this share of its median prior away.
    # A prior's smooth warp biases the planar estimate by a few per cent and, on some frames, by
    # 20-90 % (the fit cannot tell a wave from a shift); freeing only those, the pairs place
    # them from well-held neighbours, where freeing every shift lets shifts and warps trade.
    # 8 %: above the planar estimates' typical error, below the errors that cost completeness
    # (docs/benchmarks.md); inf keeps every planar estimate.
    shift_release_rel: float = 0.08
    # Prior std of the mean log scale of all frames about the start's (0.1 %).
    gauge_sigma: float = 0.001
    # RMS drift of the device camera centre per second (metres), the prior of the centre
    # corrections between consecutive training frames. ARKit drifts about 2 cm/s (docs/paper.md §5,
    # the generator's default), but along a frame's axis a correction also takes up its shift's
    # error (the two add the same constant to its pairs' depths), so the prior is set below the
    # device's rate: 1.25 cm/s, the best of the rates measured over four generator seeds (on the
    # benchmark's seed 0.5-2 cm/s all meet the targets; 2 cm/s cost another seed's studio 7
    # points; docs/benchmarks.md).
    centre_drift_m_per_s: float = 0.0125
    # Seconds between consecutive frames when the capture has no timestamps (a 24 s sweep of 48).
    frame_interval_s: float = 0.5
    # False keeps the device centres (the corrections fixed at zero).
    correct_centres: bool = True
    # Residual std of a plane pixel's relative inverse depth about its segment's plane: the
    # prior's pixel noise (0.5 %); also the Huber threshold (an object left in a segment).
    planarity_sigma: float = 0.005
    # Independent samples a plane segment counts for, as samples_per_pair for a pair.
    samples_per_segment: float = 30.0
    # Every this-many-th pixel of a segment enters its flatness term: an eighth still leaves
    # hundreds per wall for a warp of 12 nodes (4 gave the same accuracy at twice the cost).
    plane_pixel_step: int = 8
    # Re-projection rounds and Levenberg-Marquardt steps per round: 2 x 3 reach what 3 x 8 do
    # on the five synthetic rooms (docs/benchmarks.md), at a quarter of the cost.
    rounds: int = 2
    steps: int = 3

    def validate(self) -> None:
        if min(self.nodes_x, self.nodes_y, self.pixel_stride, self.plane_pixel_step, self.rounds) < 1 or self.steps < 0:
            raise ValueError("nodes_x, nodes_y, pixel_stride, plane_pixel_step and rounds must be >= 1, steps >= 0")
        require_positive(self, "crease_rel", "gate_rel", "residual_sigma", "samples_per_pair", "warp_sigma",
                         "warp_step_sigma", "shift_sigma_rel", "gauge_sigma", "centre_drift_m_per_s",
                         "frame_interval_s", "planarity_sigma", "samples_per_segment", "shift_release_rel")


@dataclass
class WarpedAlignment:
    scale: np.ndarray  # [F] alpha_t (NaN: not constrained)
    shift: np.ndarray  # [F] b_t, prior units
    nodes: np.ndarray  # [F, G] warp log factors
    centre_correction_m: np.ndarray  # [F, 3] added to each device camera centre (world axes)
    grids: list[WarpGrid]  # [F]

    def corrected_prior(self, k: int, prior: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """[P] frame k's raw prior [P] at positions xy [P, 2], shifted and unwarped: depth / alpha_k."""
        return np.exp(self.grids[k].log_factor(self.nodes[k], xy)) * (prior + self.shift[k])

    def depth(self, k: int, prior: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """[P] frame k's z-depth (metres) of its raw prior [P] at positions xy [P, 2]."""
        return self.scale[k] * self.corrected_prior(k, prior, xy)

    def viewmat(self, k: int, device: np.ndarray) -> np.ndarray:
        """[4, 4] frame k's OpenCV world-to-camera pose: the ``device`` one [4, 4], centre corrected."""
        out = device.copy()
        out[:3, 3] -= device[:3, :3] @ self.centre_correction_m[k]
        return out


def refine_with_warps(views: list[FrameView], solved: GlobalAlignment, align_cfg: GlobalAlignmentConfig,
                      cfg: WarpAlignmentConfig, times_s: np.ndarray | None = None,
                      segments: list[PlaneSamples] | None = None, fix_reference: bool = False) -> WarpedAlignment:
    """The joint refinement of ``solved`` (frames in capture order, taken at ``times_s`` [F]
    seconds; None: ``frame_interval_s`` apart) with a warp and a centre correction per frame;
    ``segments``: the frames' plane pixels, kept flat (lhgs.init.scaffold.warp.planarity).
    ``fix_reference``: frame 0's depth is the scaffold's reference as it is (its scale, shift
    and warp held; the paper's step 0) instead of the gauge holding the frames' mean depth;
    ``align_cfg.gauge``: whether frame 0's scale is held while the mean depth is."""
    count = len(views)
    # a frame may have its own intrinsics
    grids = [WarpGrid.of_image(v.K, *v.prior.shape, cfg.nodes_x, cfg.nodes_y) for v in views]
    grid = grids[0]  # the node layout, common to all frames
    size = HEAD + grid.size
    samples = pair_samples(views, replace(align_cfg, pixel_stride=cfg.pixel_stride))
    geometry = PairGeometry(views, samples)
    linked = solved.constrained.copy()
    x = np.zeros((count, size))
    x[:, LOG_SCALE] = np.log(np.where(linked, solved.scale, 1.0))
    x[:, SHIFT] = np.where(linked, solved.shift / np.where(linked, solved.scale, 1.0), 0.0)
    times = cfg.frame_interval_s * np.arange(count) if times_s is None else np.asarray(times_s, np.float64)
    prior = _Priors(np.array([v.planar_shift for v in views]), samples.prior_median, grid, cfg, x, linked, times,
                    not fix_reference)
    free = np.repeat(linked, size).reshape(count, size)
    # Under the first-frame gauge frame 0's scale is the scaffold's; under the frames' gauge the
    # mean depth hold fixes the scale and frame 0's bend is corrected like any other frame's.
    free[0, LOG_SCALE] = align_cfg.gauge != "first_frame"
    free[0, CENTRE] = False  # and its centre the device's: the corrections are relative to it
    if fix_reference:
        free[0] = False
    if not cfg.correct_centres:
        free[:, CENTRE] = False
    free = free.ravel()
    planarity = ([Planarity(segments, grids, cfg.planarity_sigma, cfg.samples_per_segment, SHIFT, HEAD)]
                 if segments else [])
    for r in range(cfg.rounds):
        alpha = np.exp(x[:, LOG_SCALE])
        rows = samples.rows(alpha, alpha * x[:, SHIFT], cfg.gate_rel, align_cfg.min_pair_fraction,
                            geometry.trans(x[:, CENTRE]), cfg.crease_rel)
        data = PairTerm(rows, linked, grids, geometry, x, cfg.samples_per_pair, cfg.residual_sigma)
        x = _levenberg_marquardt(x, [data, prior, *planarity], prior, free, cfg.steps)
        if r == 0 and cfg.rounds > 1:
            x = _release_contradicted_shifts(x, data, prior, free.reshape(x.shape), samples.prior_median,
                                             cfg.shift_release_rel)
    scale = np.where(linked, np.exp(x[:, LOG_SCALE]), np.nan)
    return WarpedAlignment(scale, np.where(linked, x[:, SHIFT], np.nan), x[:, HEAD:].copy(), x[:, CENTRE].copy(), grids)


def _release_contradicted_shifts(x: np.ndarray, data: PairTerm, prior: _Priors, free: np.ndarray, median: np.ndarray,
                                 tolerance_rel: float) -> np.ndarray:
    """x [F, U] with the shift prior dropped from every frame whose pairs contradict it by more
    than ``tolerance_rel`` of its median prior ``median`` [F] (``WarpAlignmentConfig.shift_release_rel``),
    and such a frame's shift moved to where its pairs want it. ``free`` [F, U]: the unknowns."""
    hessian, gradient = np.zeros((x.size, x.size)), np.zeros(x.size)
    data.add_to(hessian, gradient, x)
    prior.add_to(hessian, gradient, x)
    weight = prior.shift_weights()  # [F], 0: free already
    columns = np.arange(x.shape[0]) * x.shape[1] + SHIFT
    hessian[columns, columns] -= weight  # a frame's own block meets no other shift prior
    gradient[columns] -= weight * (x[:, SHIFT] - prior.mean[columns])
    wanted = _own_shift_steps(hessian, gradient, free)
    with np.errstate(invalid="ignore"):
        released = (weight > 0) & (np.abs(wanted) > tolerance_rel * median)
    prior.release_shifts(released)
    out = x.copy()
    for f in np.flatnonzero(released):
        # The frame's median depth kept: the scale follows the shift (the pairs pin that depth;
        # a whole step of scale and shift runs far along the valley where the two trade). A
        # frame whose scale is held (frame 0) was tested with it held, and moves its shift only.
        before, after = median[f] + x[f, SHIFT], median[f] + x[f, SHIFT] + wanted[f]
        if after > 0:
            out[f, SHIFT] += wanted[f]
            if free[f, LOG_SCALE]:
                out[f, LOG_SCALE] += np.log(before / after)
    return out


def _own_shift_steps(hessian: np.ndarray, gradient: np.ndarray, free: np.ndarray) -> np.ndarray:
    """[F] each frame's shift in the Gauss-Newton step of its own free unknowns (``free`` [F, U])
    with every other frame held (the gauge's curvature, a hold on all frames at once, left out);
    NaN where the shift is not free or the frame's block is singular."""
    count, size = free.shape
    out = np.full(count, np.nan)
    for f in np.flatnonzero(free[:, SHIFT]):
        idx = f * size + np.flatnonzero(free[f])
        try:
            out[f] = np.linalg.solve(hessian[np.ix_(idx, idx)], -gradient[idx])[int(free[f, :SHIFT].sum())]
        except np.linalg.LinAlgError:
            pass
    return out


class _Priors:
    """The quadratic priors, as one constant Hessian [U, U] about a mean: the shifts, the warps,
    the centre random walk and the gauge."""

    def __init__(self, planar: np.ndarray, median: np.ndarray, grid: WarpGrid, cfg: WarpAlignmentConfig,
                 start: np.ndarray, linked: np.ndarray, times_s: np.ndarray, hold_mean_depth: bool):
        count, size = start.shape
        self.count, self.size = count, size
        self.hessian = np.zeros((count * size, count * size))
        self.mean = np.zeros(count * size)  # warps and corrections about 0, shifts about their planar estimates
        diff = grid.differences()
        warp = np.eye(grid.size) / cfg.warp_sigma**2 + diff.T @ diff / cfg.warp_step_sigma**2  # [G, G]
        has_planar = np.isfinite(planar) & np.isfinite(median)
        for f in range(count):
            base = f * size
            if has_planar[f]:
                self.mean[base + SHIFT] = planar[f]
                self.hessian[base + SHIFT, base + SHIFT] = 1.0 / (cfg.shift_sigma_rel * median[f]) ** 2
            self.hessian[base + HEAD : base + size, base + HEAD : base + size] = warp
        frames = np.flatnonzero(linked)
        for a, b in zip(frames[:-1], frames[1:]):  # centre random walk between consecutive linked frames
            per_axis = cfg.centre_drift_m_per_s * max(abs(times_s[b] - times_s[a]), 1e-3) / np.sqrt(3.0)
            for axis in range(3):
                ia, ib = a * size + CENTRE.start + axis, b * size + CENTRE.start + axis
                w = 1.0 / per_axis**2
                self.hessian[ia, ia] += w
                self.hessian[ib, ib] += w
                self.hessian[ia, ib] -= w
                self.hessian[ib, ia] -= w
        gauge = np.zeros((count, size))  # the mean log scale with warp over the linked frames
        gauge[linked, LOG_SCALE] = 1.0 / linked.sum()
        gauge[linked, HEAD:] = 1.0 / (linked.sum() * grid.size)
        # ... and of the shifted median prior, so that the gauge holds the frames' median depth
        gauge[linked, SHIFT] = 1.0 / (linked.sum() * (np.nan_to_num(median, nan=1.0) + start[:, SHIFT]))[linked]
        self.gauge = gauge.ravel()  # kept apart from the Hessian: a rank-one term over every frame
        self.gauge_weight = 1.0 / cfg.gauge_sigma**2 if hold_mean_depth else 0.0
        # The log scales carry no prior but the gauge, whose mean is the start's mean log scale:
        # their means are the start's own, the warps' 0.
        self.mean[LOG_SCALE::size] = np.where(linked, start[:, LOG_SCALE], 0.0)

    def shift_weights(self) -> np.ndarray:
        """[F] each frame's shift prior weight (1 / std^2; 0: its shift is free)."""
        columns = np.arange(self.count) * self.size + SHIFT
        return self.hessian[columns, columns].copy()

    def release_shifts(self, frames: np.ndarray) -> None:
        """Drops the shift priors of ``frames`` [F] (bool)."""
        columns = np.flatnonzero(frames) * self.size + SHIFT
        self.hessian[columns, columns] = 0.0

    def cost(self, x: np.ndarray) -> float:
        d = x.ravel() - self.mean
        return 0.5 * float(d @ self.hessian @ d + self.gauge_weight * (self.gauge @ d) ** 2)

    def add_to(self, hessian: np.ndarray, gradient: np.ndarray, x: np.ndarray) -> None:
        """Adds the priors but the gauge's Hessian (see ``solve``) to ``hessian`` and ``gradient``."""
        d = x.ravel() - self.mean
        hessian += self.hessian
        gradient += self.hessian @ d + self.gauge_weight * (self.gauge @ d) * self.gauge

    def solve(self, hessian: np.ndarray, rhs: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(hessian + the gauge's rank-one Hessian)^-1 rhs over the unknowns ``idx``: one Cholesky
        factorisation and Sherman-Morrison. Dense: a few hundred unknowns with about a sixth of the
        entries non-zero (frames couple with their overlaps), which a sparse LU factorised in twice
        the time."""
        u = self.gauge[idx]
        try:
            a, b = cho_solve(cho_factor(hessian), np.stack([rhs, u], axis=1)).T
        except np.linalg.LinAlgError:  # not positive definite at this damping: a step that fails, so more damping
            return np.full(idx.size, np.nan)
        return a - b * (self.gauge_weight * (u @ a)) / (1.0 + self.gauge_weight * (u @ b))


def _levenberg_marquardt(x: np.ndarray, terms: list, prior: _Priors, free: np.ndarray, steps: int) -> np.ndarray:
    """Up to ``steps`` damped Gauss-Newton steps on the summed cost of ``terms`` (each with
    ``cost(x)`` and ``add_to(hessian, gradient, x)``; ``prior`` among them, which solves) over
    the unknowns ``free`` [F * U]."""
    cost = sum(t.cost(x) for t in terms)
    damping = 1e-3
    idx = np.flatnonzero(free)
    for _ in range(steps):
        hessian, gradient = np.zeros((x.size, x.size)), np.zeros(x.size)
        for term in terms:
            term.add_to(hessian, gradient, x)
        h, g = hessian[np.ix_(idx, idx)], gradient[idx]
        diagonal = np.diag(h) + 1e-9
        while damping < 1e6:
            step = prior.solve(h + np.diag(damping * diagonal), -g, idx)
            trial = x.ravel().copy()
            trial[idx] += step
            trial = trial.reshape(x.shape)
            trial_cost = sum(t.cost(trial) for t in terms)
            if trial_cost < cost:
                x, cost, damping = trial, trial_cost, damping * 0.3
                break
            damping *= 10.0
        else:
            break
        if np.abs(step).max() < 1e-7:
            break
    return x
