"""Global multi-frame alignment of per-frame depth priors: one scale alpha_t and one shift beta_t
per frame, solved jointly from every overlapping frame pair with the device poses.

A pixel u of frame i with depth z_i = alpha_i (D_i(u) + b_i) lands, through the relative pose
(R, t) of frame j, at the depth z = q(u) z_i + t_z in frame j, with q(u) = (R r_i(u))_z; it
must agree with frame j's own depth there, alpha_j (D_j(u_j) + b_j). Each co-visible pixel
gives one residual, the log of the ratio of the two depths:

    log(q alpha_i (D_i + b_i) + t_z) - log(alpha_j (D_j + b_j)),

taken over all pairs of overlapping frames (the loop closure of a full turn included). Each
pair's median ratio gives one equation in the log scales, solved by linear least squares with
alpha_0 = 1: the first frame's prior sets the scale (PAPER_FACTS §1 step 0); the pairs' pixels
share one smooth prior warp, so a pair is one measurement, not thousands. Log ratios are scale-free: depth residuals instead would
shrink with every alpha but the fixed one and pull the solution towards zero. Per-frame errors
no longer add up frame after frame as in a chain of two-frame fits. The shifts b_t come from
each frame's own planes (lhgs.init.planar_shift): pairs fix them only relative to each other,
not a shift common to all frames. The scale of all frames together is observable only weakly,
through the metric translations, hence the gauge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhgs.geometry.convention import invert_rigid
from lhgs.init.zbuffer import sample_bilinear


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

    def validate(self) -> None:
        if self.pixel_stride < 1 or not self.gates_rel:
            raise ValueError("pixel_stride must be >= 1 and gates_rel non-empty")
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
    constrained: np.ndarray  # [F] bool: linked to frame 0 by overlapping pairs; others are NaN
    pairs: int  # pairs that entered the final solve


@dataclass
class PairRows:
    i: int
    j: int
    q: np.ndarray  # [N] z component of frame i's rays rotated into frame j
    prior_i: np.ndarray  # [N] frame i's prior at its sampled pixels
    prior_j: np.ndarray  # [N] frame j's prior where they land
    tz: float  # z component of the relative translation, metres


def align_frames(views: list[FrameView], cfg: GlobalAlignmentConfig, reference_scale: float = 1.0) -> GlobalAlignment:
    """Per-frame scale and shift of ``views`` (capture order), frame 0's scale fixed at
    ``reference_scale`` (1: its prior sets the scale; lhgs.init.metric_scale searches it)."""
    count = len(views)
    medians = np.array([np.median(v.prior[v.prior > 0]) if (v.prior > 0).any() else np.nan for v in views])
    log_scale = np.log(reference_scale * medians[0] / medians)  # start: similar depth in every view
    # Shifts: each frame's own planarity estimate (none: no shift); pairs fix shifts only
    # relative to each other, not one common to all frames.
    shift = np.nan_to_num(np.array([v.planar_shift for v in views]))
    candidates = [(i, j) for i, j in candidate_pairs(views, cfg.max_pair_angle_fov) if views[i].usable and views[j].usable]
    constrained = np.zeros(count, bool)
    constrained[0] = True
    rows: list[PairRows] = []
    for gate in cfg.gates_rel:
        scale = np.exp(log_scale)
        rows = [r for i, j in candidates if (r := pair_rows(views[i], views[j], i, j, scale, scale * shift, gate, cfg)) is not None]
        constrained = _linked_to_first(count, rows)
        rows = [r for r in rows if constrained[r.i] and constrained[r.j]]
        if len(rows) == 0:
            break
        log_scale = _solve_log_scales(rows, count, constrained, log_scale, shift)
    scale = np.where(constrained, np.exp(log_scale), np.nan)
    return GlobalAlignment(scale, np.where(constrained, scale * shift, np.nan), constrained, len(rows))


def candidate_pairs(views: list[FrameView], max_angle_fov: float) -> list[tuple[int, int]]:
    """Frame pairs (i < j) whose optical axes are within ``max_angle_fov`` horizontal fields of view."""
    axes = np.stack([v.viewmat[2, :3] for v in views])  # camera z axes in world coordinates
    fov = 2.0 * np.arctan(0.5 * views[0].prior.shape[1] / views[0].K[0, 0])
    cos = np.clip(axes @ axes.T, -1.0, 1.0)
    i, j = np.nonzero(np.triu(np.arccos(cos) <= max_angle_fov * fov, k=1))
    return list(zip(i.tolist(), j.tolist()))


def pair_rows(a: FrameView, b: FrameView, i: int, j: int, scale: np.ndarray, shift: np.ndarray, gate: float, cfg: GlobalAlignmentConfig) -> PairRows | None:
    """The residual data of pair (i, j): frame i's sampled pixels that frame j sees consistently
    under the current scales and shifts [F] (depth = scale * prior + shift)."""
    if not (np.isfinite(scale[i]) and np.isfinite(scale[j])):
        return None
    s = cfg.pixel_stride
    h, w = a.prior.shape
    rows, cols = np.mgrid[s // 2 : h : s, s // 2 : w : s]
    d_i = a.prior[rows, cols].ravel()
    rays = np.stack([(cols.ravel() + 0.5 - a.K[0, 2]) / a.K[0, 0], (rows.ravel() + 0.5 - a.K[1, 2]) / a.K[1, 1], np.ones(d_i.size)], axis=1)
    z_i = scale[i] * d_i + shift[i]
    relative = b.viewmat @ invert_rigid(a.viewmat)
    rot, trans = relative[:3, :3], relative[:3, 3]
    rotated = rays @ rot.T  # [N, 3] camera-i rays in camera j's axes
    cam = rotated * z_i[:, None] + trans
    ok = (d_i > 0) & (z_i > 0) & (cam[:, 2] > 1e-6)
    with np.errstate(invalid="ignore", divide="ignore"):
        uv = np.stack([b.K[0, 0] * cam[:, 0] / cam[:, 2] + b.K[0, 2], b.K[1, 1] * cam[:, 1] / cam[:, 2] + b.K[1, 2]], axis=1)
    hb, wb = b.prior.shape
    ok &= (uv[:, 0] >= 0.5) & (uv[:, 0] <= wb - 0.5) & (uv[:, 1] >= 0.5) & (uv[:, 1] <= hb - 0.5)
    # Inverse depth is affine in pixel coordinates on a plane: interpolating it is exact there,
    # whereas interpolated depth is biased the same way in every pair (depth is convex).
    with np.errstate(divide="ignore"):
        inverse = np.where(b.prior > 0, 1.0 / b.prior, 0.0)
    inv_j, ok_j = sample_bilinear(inverse, b.prior > 0, np.where(ok[:, None], uv, 0.5))
    d_j = 1.0 / np.where(ok_j, inv_j, 1.0)
    z_j = scale[j] * d_j + shift[j]
    ok &= ok_j & (z_j > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok &= np.abs(cam[:, 2] - z_j) <= gate * z_j
    if ok.sum() < max(cfg.min_pair_fraction * d_i.size, 8):
        return None
    return PairRows(i, j, rotated[ok, 2], d_i[ok], d_j[ok], float(trans[2]))


def _linked_to_first(count: int, rows: list[PairRows]) -> np.ndarray:
    """[F] bool: frames connected to frame 0 through pairs (a flood fill over the pair graph)."""
    linked = np.zeros(count, bool)
    linked[0] = True
    changed = True
    while changed:
        changed = False
        for r in rows:
            if linked[r.i] != linked[r.j]:
                linked[r.i] = linked[r.j] = True
                changed = True
    return linked


def _solve_log_scales(rows: list[PairRows], count: int, constrained: np.ndarray, log_scale: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Log scales [F] from each pair's median log depth ratio at the current shifts: the linear
    least squares over log alpha (log alpha_0 kept) of  log alpha_j - log alpha_i = median ratio."""
    x = np.stack([log_scale, shift], axis=1).ravel()
    free = np.flatnonzero(constrained)[1:]
    column = np.full(count, -1)
    column[free] = np.arange(free.size)
    design = np.zeros((len(rows), free.size))
    target = np.zeros(len(rows))
    for k, r in enumerate(rows):
        residual = log_ratios(r, x)
        target[k] = np.nanmedian(residual) - x[2 * r.i] + x[2 * r.j]  # the ratio without the current scales
        for frame, sign in ((r.j, 1.0), (r.i, -1.0)):
            if column[frame] >= 0:
                design[k, column[frame]] += sign
            elif frame == 0:
                target[k] -= sign * log_scale[0]  # the fixed reference moves to the known side
    out = log_scale.copy()
    out[free] = np.linalg.lstsq(design, target, rcond=None)[0]
    return out


def log_ratios(r: PairRows, x: np.ndarray) -> np.ndarray:
    """Log depth ratios [N] of pair ``r`` at x = (log alpha_t, b_t) interleaved [2F]."""
    alpha_i, b_i, alpha_j, b_j = np.exp(x[2 * r.i]), x[2 * r.i + 1], np.exp(x[2 * r.j]), x[2 * r.j + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.log(r.q * alpha_i * (r.prior_i + b_i) + r.tz) - np.log(alpha_j * (r.prior_j + b_j))
