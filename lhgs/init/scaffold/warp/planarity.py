"""The flatness of each frame's planes, as a term of the joint warp alignment.

Pairs of frames see a warp only relative to the others': one shared by every frame as a
function of the viewing direction (the room "bigger to the east") is consistent in every
overlap. Walls are flat, and a warp bends them: on a plane, inverse z-depth is affine in the
normalised image coordinates, so each plane segment's corrected inverse depth

    y(u) = exp(-c_t(u)) / (D_t(u) + b_t)

must lie in the span of (x, y, 1) over its pixels. The residual is the part of y outside that
span, relative to its mean; it depends on the frame's shift and warp only (not its scale),
and only a warp constant over the segment leaves it zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lhgs.init.huber import huber_cost, huber_weights
from lhgs.init.scaffold.warp.field import WarpGrid


@dataclass
class PlaneSamples:
    """One frame's pixels on one plane segment."""

    frame: int
    prior: np.ndarray  # [n] raw prior (prior units)
    xy: np.ndarray  # [n, 2] normalised camera coordinates


class Planarity:
    """The robust flatness cost of all segments, each weighing ``samples_per_segment`` samples
    of residual std ``sigma`` (relative inverse depth), over unknowns laid out per frame as
    (.., b at ``shift_col``, warp nodes from ``node_col`` to the last column); ``grids``: each
    frame's warp grid.

    All segments' samples lie end to end (segment k owns ``bounds[k]:bounds[k + 1]``) so that
    one compiled pass evaluates them: a Python loop over a few hundred small segments cost ten
    times the arithmetic."""

    def __init__(self, segments: list[PlaneSamples], grids: list[WarpGrid], sigma: float, samples_per_segment: float,
                 shift_col: int, node_col: int):
        self.sigma = sigma
        self.shift_col, self.node_col = shift_col, node_col
        counts = np.array([len(seg.prior) for seg in segments], np.int64)
        self.bounds = np.concatenate([[0], np.cumsum(counts)])  # [S + 1]
        self.frame = np.array([seg.frame for seg in segments], np.int64)  # [S]
        self.prior = np.concatenate([seg.prior for seg in segments]).astype(np.float64)  # [N]
        # [N, 3] per segment, an orthonormal basis of the span of (x, y, 1) over its samples
        self.basis = np.concatenate([np.linalg.qr(np.column_stack([seg.xy, np.ones(len(seg.prior))]))[0]
                                     for seg in segments])
        bilinear = [grids[seg.frame].bilinear(seg.xy) for seg in segments]
        self.index = np.concatenate([b[0] for b in bilinear])  # [N, 4] warp node of each bilinear weight
        self.bilinear = np.concatenate([b[1] for b in bilinear])  # [N, 4]
        # [N] each sample's share of its segment
        self.weight = np.repeat(samples_per_segment / counts / sigma**2, counts)

    def _residuals(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At x [F, U]: residuals [N], corrected inverse depths y [N] and each segment's mean y [S]."""
        r, y, mean = np.empty(len(self.prior)), np.empty(len(self.prior)), np.empty(len(self.frame))
        _residual_kernel(self.bounds, self.frame, self.prior, self.basis, self.index, self.bilinear,
                         np.ascontiguousarray(x, np.float64), self.shift_col, self.node_col, r, y, mean)
        return r, y, mean

    def cost(self, x: np.ndarray) -> float:
        return huber_cost(np.abs(self._residuals(x)[0]), self.sigma, self.weight)

    def add_to(self, hessian: np.ndarray, gradient: np.ndarray, x: np.ndarray) -> None:
        """Adds the Gauss-Newton terms (IRLS weights, the mean held) to ``hessian`` [U, U] and ``gradient`` [U]."""
        r, y, mean = self._residuals(x)
        w = self.weight * huber_weights(np.abs(r), self.sigma)
        _gauss_newton_kernel(self.bounds, self.frame, self.prior, self.basis, self.index, self.bilinear,
                             np.ascontiguousarray(x, np.float64), self.shift_col, self.node_col, r, y, mean, w, hessian,
                             gradient)


@numba.njit(cache=True)
def _residual_kernel(bounds, frame, prior, basis, index, bilinear, x, shift_col, node_col, r, y, mean):
    """Writes each sample's corrected inverse depth ``y`` [N], its residual ``r`` [N] (the part
    outside its segment's basis span, over the segment's mean) and the means [S]."""
    for k in range(frame.size):
        f, lo, hi = frame[k], bounds[k], bounds[k + 1]
        total, c0, c1, c2 = 0.0, 0.0, 0.0, 0.0
        for i in range(lo, hi):
            log_factor = 0.0
            for a in range(4):
                log_factor += bilinear[i, a] * x[f, node_col + index[i, a]]
            y[i] = np.exp(-log_factor) / (prior[i] + x[f, shift_col])
            total += y[i]
            c0 += basis[i, 0] * y[i]
            c1 += basis[i, 1] * y[i]
            c2 += basis[i, 2] * y[i]
        mean[k] = total / (hi - lo)
        for i in range(lo, hi):
            r[i] = (y[i] - basis[i, 0] * c0 - basis[i, 1] * c1 - basis[i, 2] * c2) / mean[k]


@numba.njit(cache=True)
def _gauss_newton_kernel(bounds, frame, prior, basis, index, bilinear, x, shift_col, node_col, r, y, mean, w, hessian,
                         gradient):
    """Adds, per segment, J^T W J to ``hessian`` [F U, F U] and J^T W r to ``gradient`` [F U] over
    its frame's shift and nodes, J the residuals' Jacobian with the mean held: d y / d (b, nodes)
    projected off the basis span, over the mean."""
    size = x.shape[1]
    m = 1 + size - node_col  # the shift and the nodes
    cols = np.empty(m, np.int64)
    for k in range(frame.size):
        f, lo, hi = frame[k], bounds[k], bounds[k + 1]
        raw = np.zeros((hi - lo, m))  # d y / d (b, nodes)
        span = np.zeros((3, m))  # basis^T raw
        for i in range(lo, hi):
            row = i - lo
            raw[row, 0] = -y[i] / (prior[i] + x[f, shift_col])
            for a in range(4):
                raw[row, 1 + index[i, a]] -= y[i] * bilinear[i, a]
            for c in range(m):
                for d in range(3):
                    span[d, c] += basis[i, d] * raw[row, c]
        block, grad = np.zeros((m, m)), np.zeros(m)
        jac = np.empty(m)
        for i in range(lo, hi):
            row = i - lo
            for c in range(m):
                jac[c] = (raw[row, c] - basis[i, 0] * span[0, c] - basis[i, 1] * span[1, c]
                          - basis[i, 2] * span[2, c]) / mean[k]
            for c in range(m):
                wc = w[i] * jac[c]
                grad[c] += wc * r[i]
                for d in range(c, m):  # the upper triangle; the block is symmetric
                    block[c, d] += wc * jac[d]
        cols[0] = f * size + shift_col
        for c in range(1, m):
            cols[c] = f * size + node_col + c - 1
        for c in range(m):
            gradient[cols[c]] += grad[c]
            for d in range(m):
                hessian[cols[c], cols[d]] += block[min(c, d), max(c, d)]
