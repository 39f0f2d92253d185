"""The pair term of the joint warp alignment (lhgs.init.scaffold.warp.alignment): every sample of every
overlapping pair, a pixel of frame i carried into frame j, compared with frame j's depth where it
lands, as the log depth ratio

    r = log(q alpha_i exp(c_i(u)) (D_i + b_i) + t_z + a . (d_i - d_j))
        - log(alpha_j exp(c_j(u_j)) (D_j(u_j) + g . (d_i - d_j - start) + b_j)),

with q the z component of frame i's ray in frame j, t_z the device translation along frame j's
axis a, d the centre corrections (world metres) and g the first-order change of frame j's prior
where the sample lands as the centres move (from its gradient at the round's landing). Robust
(Huber), each pair weighing the same. The residuals and the Gauss-Newton terms are compiled:
one pass per evaluation, each sample's 18 derivatives accumulated where they are computed.
"""

from __future__ import annotations

import numba
import numpy as np

from lhgs.init.huber import huber_cost, huber_weights
from lhgs.init.scaffold.global_alignment import FrameView
from lhgs.init.scaffold.pair_samples import PairRows, PairSamples
from lhgs.init.scaffold.warp.field import WarpGrid
from lhgs.init.scaffold.warp.unknowns import CENTRE, CENTRE_START, HEAD, LOG_SCALE, SHIFT


def bilinear_per_frame(grids: list[WarpGrid], frames: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node indices and bilinear weights [N, 4] of positions xy [N, 2] on the grids of their ``frames`` [N]."""
    if all(g == grids[0] for g in grids):
        return grids[0].bilinear(xy)
    index, weight = np.zeros((len(xy), 4), np.int64), np.zeros((len(xy), 4))
    for f in np.unique(frames):
        sel = frames == f
        index[sel], weight[sel] = grids[f].bilinear(xy[sel])
    return index, weight


class PairGeometry:
    """Per pair: frame j's rotation (world to camera), to move the relative translations with the centres."""

    def __init__(self, views: list[FrameView], samples: PairSamples):
        self.samples = samples
        self.rot_j = np.array([views[j].viewmat[:3, :3] for j in samples.j]).reshape(-1, 3, 3)  # [P, 3, 3]

    def trans(self, correction: np.ndarray) -> np.ndarray:
        """[P, 3] relative translations (camera j axes, metres) with centre corrections [F, 3]:
        R_j (c_i - c_j) with every c moved by its correction."""
        moved = correction[self.samples.i] - correction[self.samples.j]  # [P, 3]
        return self.samples.trans + np.einsum("pij,pj->pi", self.rot_j, moved)


class PairTerm:
    """The samples of one round, with what does not change within it: pair weights, warp nodes,
    and where each sample landed, to move it with the centre corrections to first order.
    ``samples_per_pair`` and ``residual_sigma``: see WarpAlignmentConfig."""

    def __init__(self, rows: PairRows, linked: np.ndarray, grids: list[WarpGrid], geometry: PairGeometry, x: np.ndarray,
                 samples_per_pair: float, residual_sigma: float):
        keep = np.flatnonzero(linked[rows.frame_i] & linked[rows.frame_j])
        self.fi, self.fj, self.q, self.d_i, self.d_j = (rows.frame_i[keep], rows.frame_j[keep], rows.q[keep],
                                                        rows.prior_i[keep], rows.prior_j[keep])
        pair = rows.pair[keep]
        rot_j = geometry.rot_j[pair]  # [N, 3, 3] frame j's rotation, world to camera
        self.axis = np.ascontiguousarray(rot_j[:, 2])  # [N, 3] frame j's view axis in world axes
        self.start = x[:, CENTRE].copy()  # [F, 3] the round's centre corrections
        # The device translation along it: the round's minus its corrections, which the residual adds back.
        self.tz = rows.tz[keep] - (self.axis * (self.start[self.fi] - self.start[self.fj])).sum(1)
        self.weight = samples_per_pair / np.bincount(pair, minlength=rows.i.size)[pair] / residual_sigma**2  # [N]
        self.huber = residual_sigma
        self.index_i, self.bil_i = bilinear_per_frame(grids, self.fi, rows.xy_i[keep])
        self.index_j, self.bil_j = bilinear_per_frame(grids, self.fj, rows.xy_j[keep])
        # d (u, v) / d (camera-j point) at the landing, pixels per metre, as [N, 2, 3] rows:
        # fx / z (1, 0, -x/z) and fy / z (0, 1, -y/z), z the landing depth of the round.
        xy, fxy = rows.xy_j[keep], geometry.samples.intrinsics[pair, :2]
        warp_i = np.exp((self.bil_i * x[self.fi[:, None], HEAD + self.index_i]).sum(1))
        z = self.q * np.exp(x[self.fi, LOG_SCALE]) * warp_i * (self.d_i + x[self.fi, SHIFT]) + rows.tz[keep]
        pixel_jac = np.zeros((keep.size, 2, 3))
        pixel_jac[:, 0, 0], pixel_jac[:, 0, 2] = fxy[:, 0] / z, -fxy[:, 0] * xy[:, 0] / z
        pixel_jac[:, 1, 1], pixel_jac[:, 1, 2] = fxy[:, 1] / z, -fxy[:, 1] * xy[:, 1] / z
        # d prior_j / d (frame i's centre, world axes) [N, 3]; frame j's is its negative.
        self.prior_jac = np.einsum("nk,nkc,ncw->nw", rows.grad_j[keep], pixel_jac, rot_j)

    def _arrays(self) -> tuple:
        return (self.fi, self.fj, self.q, self.d_i, self.d_j, self.tz, self.axis, self.prior_jac, self.start,
                self.index_i, self.bil_i, self.index_j, self.bil_j)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """[N] log depth ratios at x [F, U]; 10 Huber thresholds where one is not finite."""
        out = np.empty(self.fi.size)
        _residuals_kernel(np.ascontiguousarray(x), *self._arrays(), self.huber, out)
        return out

    def cost(self, x: np.ndarray) -> float:
        return huber_cost(np.abs(self.residuals(x)), self.huber, self.weight)

    def add_to(self, hessian: np.ndarray, gradient: np.ndarray, x: np.ndarray) -> None:
        """Adds the Gauss-Newton Hessian [U, U] and gradient [U] of the robust cost at x [F, U] (IRLS weights)."""
        robust = self.weight * huber_weights(np.abs(self.residuals(x)), self.huber)
        _gauss_newton_kernel(np.ascontiguousarray(x), *self._arrays(), robust, hessian, gradient)


@numba.njit(cache=True, inline="always")
def _sample(n, x, fi, fj, q, d_i, d_j, tz, axis, prior_jac, start, index_i, bil_i, index_j, bil_j):
    """Sample n at x [F, U]: (log ratio, frame i's carried depth, that plus the translation,
    frame j's shifted prior where it lands)."""
    a, b = fi[n], fj[n]
    log_warp_i, log_warp_j = 0.0, 0.0
    for k in range(4):
        log_warp_i += bil_i[n, k] * x[a, HEAD + index_i[n, k]]
        log_warp_j += bil_j[n, k] * x[b, HEAD + index_j[n, k]]
    carried = q[n] * np.exp(x[a, LOG_SCALE] + log_warp_i) * (d_i[n] + x[a, SHIFT])
    along, landing = 0.0, 0.0
    for c in range(3):
        moved = x[a, CENTRE_START + c] - x[b, CENTRE_START + c]
        along += axis[n, c] * moved
        landing += prior_jac[n, c] * (moved - (start[a, c] - start[b, c]))
    total = carried + tz[n] + along
    prior_j = d_j[n] + landing + x[b, SHIFT]
    own = np.exp(x[b, LOG_SCALE] + log_warp_j) * prior_j
    r = np.log(total / own) if total > 0 and own > 0 else np.nan
    return r, carried, total, prior_j


@numba.njit(cache=True, parallel=True)
def _residuals_kernel(x, fi, fj, q, d_i, d_j, tz, axis, prior_jac, start, index_i, bil_i, index_j, bil_j, huber, out):
    """Writes ``out`` [N]: each sample's log ratio (``_sample``), 10 ``huber`` where not finite."""
    for n in numba.prange(fi.size):
        r = _sample(n, x, fi, fj, q, d_i, d_j, tz, axis, prior_jac, start, index_i, bil_i, index_j, bil_j)[0]
        out[n] = r if np.isfinite(r) else 10.0 * huber


@numba.njit(cache=True)
def _gauss_newton_kernel(x, fi, fj, q, d_i, d_j, tz, axis, prior_jac, start, index_i, bil_i, index_j, bil_j, weight,
                         hessian, gradient):
    """Adds every sample's Gauss-Newton terms, weighted by ``weight`` [N] (the IRLS weights), to
    ``hessian`` [U, U] and ``gradient`` [U]: its 18 derivatives, by frame i's then frame j's unknowns (log scale,
    shift, centre, 4 warp nodes). A sample without a finite ratio adds nothing."""
    size = x.shape[1]
    cols = np.empty(18, np.int64)
    vals = np.empty(18)
    for n in range(fi.size):
        r, carried, total, prior_j = _sample(n, x, fi, fj, q, d_i, d_j, tz, axis, prior_jac, start, index_i, bil_i,
                                             index_j, bil_j)
        if not np.isfinite(r):
            continue
        share = carried / total  # d r / d log(carried)
        base_i, base_j = fi[n] * size, fj[n] * size
        cols[0], vals[0] = base_i + LOG_SCALE, share
        cols[1], vals[1] = base_i + SHIFT, share / (d_i[n] + x[fi[n], SHIFT])
        cols[9], vals[9] = base_j + LOG_SCALE, -1.0
        cols[10], vals[10] = base_j + SHIFT, -1.0 / prior_j
        for c in range(3):
            d_centre = axis[n, c] / total - prior_jac[n, c] / prior_j  # d r / d (frame i's centre)
            cols[2 + c], vals[2 + c] = base_i + CENTRE_START + c, d_centre
            cols[11 + c], vals[11 + c] = base_j + CENTRE_START + c, -d_centre
        for k in range(4):
            cols[5 + k], vals[5 + k] = base_i + HEAD + index_i[n, k], share * bil_i[n, k]
            cols[14 + k], vals[14 + k] = base_j + HEAD + index_j[n, k], -bil_j[n, k]
        for a in range(18):
            wa = weight[n] * vals[a]
            gradient[cols[a]] += wa * r
            for b in range(18):
                hessian[cols[a], cols[b]] += wa * vals[b]
