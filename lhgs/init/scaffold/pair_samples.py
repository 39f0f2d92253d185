"""Co-visible pixel samples of all overlapping frame pairs, stacked into one set of arrays.

What does not depend on the frames' scales and shifts (frame i's sampled pixels, their prior and
their rays rotated into frame j, the relative translation, frame j's inverse-depth map) is
computed once; every evaluation at a new set of scales (the passes of the global alignment, the
candidates of the metric scale search) is then a few array operations over all pairs together
instead of one Python call per pair.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from lhgs.geometry.convention import invert_rigid
from lhgs.init.scaffold.zbuffer import bilinear_at

if TYPE_CHECKING:
    from lhgs.init.scaffold.global_alignment import FrameView


@dataclass
class PairRows:
    """The consistent samples of the pairs at one set of scales and shifts."""

    i: np.ndarray  # [P] frame i of each candidate pair
    j: np.ndarray  # [P] frame j of each candidate pair
    kept: np.ndarray  # [P] bool: enough consistent samples for the pair to count
    pair: np.ndarray  # [N] candidate pair of each sample (kept pairs only)
    frame_i: np.ndarray  # [N] frame i of each sample's pair
    frame_j: np.ndarray  # [N] frame j of each sample's pair
    q: np.ndarray  # [N] z component of frame i's ray rotated into frame j
    prior_i: np.ndarray  # [N] frame i's prior at its sampled pixel
    prior_j: np.ndarray  # [N] frame j's prior where it lands
    tz: np.ndarray  # [N] z component of the pair's relative translation, metres
    xy_i: np.ndarray  # [N, 2] the sample's position in frame i, normalised camera coordinates
    xy_j: np.ndarray  # [N, 2] where it lands in frame j, normalised camera coordinates
    grad_j: np.ndarray  # [N, 2] d prior_j / d (u, v) there (prior units per pixel)


@dataclass
class PairRatios:
    """Every sample's log depth ratio at one set of scales and shifts, in place (samples stay
    grouped by pair), for the statistics that need no more than a value per sample."""

    kept: np.ndarray  # [P] bool: enough consistent samples for the pair to count
    log_ratio: np.ndarray  # [N] log(frame i's depth carried into frame j / frame j's there); NaN: not consistent
    start: np.ndarray  # [P + 1] each pair's first sample; pair p owns log_ratio[start[p]:start[p + 1]]

    def medians(self) -> np.ndarray:
        """[P] each pair's median log ratio over its consistent samples (NaN: none)."""
        out = np.empty(self.kept.size)
        _group_median_kernel(self.log_ratio, self.start, out)
        return out

    def capped_means(self, cap: float) -> np.ndarray:
        """[P] each pair's mean of min(|log ratio|, cap) over its consistent samples; ``cap``
        for a pair not kept (fully inconsistent)."""
        return _capped_means(self.log_ratio, self.start, self.kept, cap)


class PairSamples:
    """Frame i's every ``stride``-th pixel (rows and columns) of each pair (i, j) in ``pairs``."""

    def __init__(self, views: list[FrameView], pairs: list[tuple[int, int]], stride: int):
        self.i = np.array([p[0] for p in pairs], dtype=np.int64)  # [P]
        self.j = np.array([p[1] for p in pairs], dtype=np.int64)  # [P]
        self.sampled = np.zeros(len(pairs))  # [P] frame i's sampled pixels, positive prior or not
        self.shapes = np.array([v.prior.shape for v in views], dtype=np.int64).reshape(-1, 2)  # [F, 2] (H, W)
        # [F] median positive prior (prior units), NaN: none; every alignment starts from it.
        self.prior_median = np.array([np.median(v.prior[v.prior > 0]) if (v.prior > 0).any() else np.nan
                                      for v in views])
        pair, prior_i, rotated, trans, intrinsics, xy = [], [], [], [], [], []
        for k, (i, j) in enumerate(pairs):
            a, b = views[i], views[j]
            h, w = a.prior.shape
            rows, cols = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
            d_i = a.prior[rows, cols].ravel()
            self.sampled[k] = d_i.size
            keep = d_i > 0
            rays = np.stack([(cols.ravel() + 0.5 - a.K[0, 2]) / a.K[0, 0], (rows.ravel() + 0.5 - a.K[1, 2]) / a.K[1, 1],
                             np.ones(d_i.size)], axis=1)[keep]
            relative = b.viewmat @ invert_rigid(a.viewmat)
            pair.append(np.full(int(keep.sum()), k))
            prior_i.append(d_i[keep])
            xy.append(rays[:, :2])
            rotated.append(rays @ relative[:3, :3].T)  # camera-i rays in camera j's axes
            trans.append(relative[:3, 3])
            intrinsics.append((b.K[0, 0], b.K[1, 1], b.K[0, 2], b.K[1, 2]))
        self.pair = np.concatenate(pair) if pairs else np.zeros(0, np.int64)  # [N]
        self.prior_i = np.concatenate(prior_i) if pairs else np.zeros(0)  # [N] prior units
        self.rotated = np.concatenate(rotated) if pairs else np.zeros((0, 3))  # [N, 3]
        self.xy_i = np.concatenate(xy) if pairs else np.zeros((0, 2))  # [N, 2] normalised camera coordinates in frame i
        self.trans = np.array(trans).reshape(-1, 3)  # [P, 3] metres
        self.intrinsics = np.array(intrinsics).reshape(-1, 4)  # [P, 4] fx, fy, cx, cy of frame j (pixels)
        self.frame_i, self.frame_j = self.i[self.pair], self.j[self.pair]  # [N] frames of each sample
        self.q = self.rotated[:, 2].copy()  # [N] contiguous for the per-pass gathers
        # [P + 1]
        self.start = np.concatenate([[0], np.cumsum(np.bincount(self.pair, minlength=len(pairs)))]).astype(np.int64)
        # Inverse depth is affine in pixel coordinates on a plane: interpolating it is exact there,
        # whereas interpolated depth is biased the same way in every pair (depth is convex).
        height, width = self.shapes.max(0) if len(views) else (0, 0)
        self.valid = np.zeros((len(views), height, width), bool)  # [F, H, W]
        self.inverse = np.zeros((len(views), height, width))  # [F, H, W] 1 / prior
        for f, v in enumerate(views):
            h, w = v.prior.shape
            self.valid[f, :h, :w] = v.prior > 0
            self.inverse[f, :h, :w][self.valid[f, :h, :w]] = 1.0 / v.prior[v.prior > 0]

    def rows(self, scale: np.ndarray, shift: np.ndarray, gate: float, min_fraction: float, trans: np.ndarray,
             crease_rel: float) -> PairRows:
        """The samples frame j sees consistently under the scales and shifts [F] (depth = scale *
        prior + shift) and the pairs' relative translations ``trans`` [P, 3] (metres): relative
        depth difference at most ``gate``, landing where frame j's inverse prior is locally affine
        (second differences over one pixel at most ``crease_rel`` of it: off edges and creases);
        with their positions and frame j's prior gradient where each lands. A pair with fewer than
        ``min_fraction`` of its sampled pixels (and 8) left is dropped whole."""
        pair = self.pair
        trans = np.ascontiguousarray(trans, np.float64)
        ok, d_j, xy_j, grad_j = (np.empty(pair.size, bool), np.empty(pair.size), np.empty((pair.size, 2)),
                                 np.empty((pair.size, 2)))
        _consistent_kernel(np.asarray(scale, np.float64), np.asarray(shift, np.float64), float(gate), pair, self.i,
                           self.j, self.prior_i, self.rotated, trans, self.intrinsics, self.inverse, self.valid,
                           self.shapes, float(crease_rel), ok, d_j, xy_j, grad_j)
        kept = _kept_pairs(ok, self.start, np.maximum(min_fraction * self.sampled, 8))
        rows = np.flatnonzero(ok & kept[pair])  # the ok samples of kept pairs, in order
        return PairRows(self.i, self.j, kept, pair[rows], self.frame_i[rows], self.frame_j[rows], self.q[rows],
                        self.prior_i[rows], d_j[rows], trans[pair[rows], 2], self.xy_i[rows], xy_j[rows], grad_j[rows])

    def ratios(self, scale: np.ndarray, shift: np.ndarray, gate: float, min_fraction: float) -> PairRatios:
        """The log depth ratios of the samples ``rows`` keeps under the same arguments (NaN for
        the others), computed where each sample lands instead of gathered afterwards: what the
        global alignment's passes and the metric scale search's profile need."""
        log_ratio = np.empty(self.pair.size)
        _ratio_kernel(np.asarray(scale, np.float64), np.asarray(shift, np.float64), float(gate), self.pair, self.i,
                      self.j, self.prior_i, self.rotated, self.trans, self.intrinsics, self.inverse, self.valid,
                      self.shapes, log_ratio)
        kept = _drop_thin_pairs(log_ratio, self.start, np.maximum(min_fraction * self.sampled, 8))
        return PairRatios(kept, log_ratio, self.start)


# Compiled: the metric scale search evaluates about 250k samples per pass, 92 passes a run; numpy
# spent 34 ms a pass on its two dozen full-length temporaries (docs/benchmarks.md). The pass is
# memory-bound: the per-pair constants are read through each sample's pair, not copied per sample.
@numba.njit(cache=True, parallel=True)
def _consistent_kernel(scale, shift, gate, pair, pair_i, pair_j, prior_i, rotated, trans, intrinsics, inverse, valid,
                       shapes, crease_rel, ok, d_j, xy_j, grad_j):
    """Writes ``ok`` [N] (sample n lands inside frame j, on a valid prior, within the relative
    depth ``gate``, its neighbours one pixel away inside the image and valid, off creases: see
    PairSamples.rows), ``d_j`` [N] (frame j's prior there, 1 where it has none), ``xy_j`` [N, 2]
    (where it lands, normalised camera coordinates of frame j) and ``grad_j`` [N, 2] (frame j's
    prior gradient there by central differences), the last two for ok samples, for scale, shift
    [F]; pair, prior_i [N]; rotated [N, 3]; per pair pair_i, pair_j [P], trans [P, 3] (metres) and
    intrinsics [P, 4] (fx, fy, cx, cy of frame j, pixels); inverse, valid [F, H, W]; shapes [F, 2]."""
    for n in numba.prange(prior_i.size):
        p = pair[n]
        fj = pair_j[p]
        ok[n], x, y, z, u, v, inv, z_j = _land(n, scale, shift, gate, pair, pair_i, pair_j, prior_i, rotated, trans,
                                               intrinsics, inverse, valid, shapes)
        d_j[n] = 1.0 / inv if np.isfinite(inv) else 1.0
        if ok[n]:
            # The differences need their neighbours inside the image (a clamped one sees no crease).
            inside = u >= 1.5 and u <= shapes[fj, 1] - 1.5 and v >= 1.5 and v <= shapes[fj, 0] - 1.5
            right, ok_r = bilinear_at(inverse, valid, shapes, fj, u + 1.0, v)
            left, ok_l = bilinear_at(inverse, valid, shapes, fj, u - 1.0, v)
            down, ok_d = bilinear_at(inverse, valid, shapes, fj, u, v + 1.0)
            up, ok_u = bilinear_at(inverse, valid, shapes, fj, u, v - 1.0)
            # Inverse depth is affine in the pixel position on a plane: a second difference above
            # the tolerance is an edge or a crease, where the interpolation mixes two surfaces.
            bent = max(abs(right + left - 2.0 * inv), abs(down + up - 2.0 * inv)) > crease_rel * inv
            ok[n] = inside and ok_r and ok_l and ok_d and ok_u and not bent
            xy_j[n, 0], xy_j[n, 1] = x / z, y / z
            # d prior = -d inverse * prior^2
            grad_j[n, 0] = -0.5 * (right - left) * d_j[n] * d_j[n]
            grad_j[n, 1] = -0.5 * (down - up) * d_j[n] * d_j[n]


@numba.njit(cache=True, inline="always")
def _land(n, scale, shift, gate, pair, pair_i, pair_j, prior_i, rotated, trans, intrinsics, inverse, valid, shapes):
    """Sample n carried into frame j (arguments as ``_consistent_kernel``'s): (consistent, its
    camera-j position x, y, z (metres), pixel u, v, frame j's inverse prior there, frame j's
    depth there z_j; NaN where it does not land on a valid prior)."""
    p = pair[n]
    fi, fj = pair_i[p], pair_j[p]
    z_i = scale[fi] * prior_i[n] + shift[fi]
    x, y, z = rotated[n, 0] * z_i + trans[p, 0], rotated[n, 1] * z_i + trans[p, 1], rotated[n, 2] * z_i + trans[p, 2]
    if not (np.isfinite(scale[fi]) and np.isfinite(scale[fj]) and z_i > 0 and z > 1e-6):
        return False, x, y, z, np.nan, np.nan, np.nan, np.nan
    u = intrinsics[p, 0] * x / z + intrinsics[p, 2]
    v = intrinsics[p, 1] * y / z + intrinsics[p, 3]
    if not (u >= 0.5 and u <= shapes[fj, 1] - 0.5 and v >= 0.5 and v <= shapes[fj, 0] - 0.5):
        return False, x, y, z, u, v, np.nan, np.nan
    inv, ok_j = bilinear_at(inverse, valid, shapes, fj, u, v)
    if not ok_j:
        return False, x, y, z, u, v, np.nan, np.nan
    z_j = scale[fj] * (1.0 / inv) + shift[fj]
    return z_j > 0 and abs(z - z_j) <= gate * z_j, x, y, z, u, v, inv, z_j


@numba.njit(cache=True, parallel=True)
def _ratio_kernel(scale, shift, gate, pair, pair_i, pair_j, prior_i, rotated, trans, intrinsics, inverse, valid, shapes,
                  log_ratio):
    """Writes ``log_ratio`` [N]: log(z / z_j) of each consistent sample (``_land``), NaN for the others.
    One log of the ratio, not a difference of two: the loop then runs in a third of the time."""
    for n in numba.prange(prior_i.size):
        ok, _, _, z, _, _, _, z_j = _land(n, scale, shift, gate, pair, pair_i, pair_j, prior_i, rotated, trans,
                                          intrinsics, inverse, valid, shapes)
        log_ratio[n] = np.log(z / z_j) if ok else np.nan


@numba.njit(cache=True)
def _kept_pairs(ok, start, min_count):
    """kept [P]: the pairs (samples start[p]:start[p + 1]) with at least ``min_count`` [P] samples ``ok`` [N]."""
    kept = np.zeros(min_count.size, np.bool_)
    for p in range(min_count.size):
        kept[p] = ok[start[p] : start[p + 1]].sum() >= min_count[p]
    return kept


@numba.njit(cache=True)
def _drop_thin_pairs(log_ratio, start, min_count):
    """kept [P] (``_kept_pairs`` of the consistent, non-NaN samples); the samples of the pairs
    not kept are set to NaN in ``log_ratio`` [N]."""
    kept = _kept_pairs(~np.isnan(log_ratio), start, min_count)
    for p in range(min_count.size):
        if not kept[p]:
            log_ratio[start[p] : start[p + 1]] = np.nan
    return kept


@numba.njit(cache=True)
def _capped_means(log_ratio, start, kept, cap):
    out = np.full(kept.size, cap)
    for p in range(kept.size):
        if kept[p]:
            total, count = 0.0, 0
            for n in range(start[p], start[p + 1]):
                if not np.isnan(log_ratio[n]):
                    total += min(abs(log_ratio[n]), cap)
                    count += 1
            out[p] = total / count
    return out


@numba.njit(cache=True, parallel=True)
def _group_median_kernel(values, start, out):
    """``out`` [G]: the nanmedian of each run values[start[g]:start[g + 1]] of ``values`` [N]."""
    for g in numba.prange(out.size):
        run = values[start[g] : start[g + 1]]
        run = run[~np.isnan(run)]
        size = run.size
        if size == 0:
            out[g] = np.nan
            continue
        # Two order statistics, not a sort: the upper middle, then the largest value below it.
        run = np.partition(run, size // 2)
        high = run[size // 2]
        out[g] = 0.5 * (run[: size // 2].max() + high) if size % 2 == 0 else high
