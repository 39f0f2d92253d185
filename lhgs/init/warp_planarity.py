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

import numpy as np

from lhgs.init.huber import huber_cost, huber_weights
from lhgs.init.warp_field import WarpGrid


@dataclass
class PlaneSamples:
    """One frame's pixels on one plane segment."""

    frame: int
    prior: np.ndarray  # [n] raw prior (prior units)
    xy: np.ndarray  # [n, 2] normalised camera coordinates


class Planarity:
    """The robust flatness cost of all segments, each weighing ``samples_per_segment`` samples
    of residual std ``sigma`` (relative inverse depth), over unknowns laid out per frame as
    (.., b at ``shift_col``, warp nodes from ``node_col``); ``grids``: each frame's warp grid."""

    def __init__(self, segments: list[PlaneSamples], grids: list[WarpGrid], sigma: float, samples_per_segment: float, shift_col: int, node_col: int):
        self.segments = segments
        self.sigma = sigma
        self.shift_col, self.node_col = shift_col, node_col
        self.basis, self.bilinear, self.weight = [], [], []
        for seg in segments:
            design = np.column_stack([seg.xy, np.ones(len(seg.prior))])
            self.basis.append(np.linalg.qr(design)[0])  # [n, 3] orthonormal span of (x, y, 1)
            grid = grids[seg.frame]
            index, weight = grid.bilinear(seg.xy)
            dense = np.zeros((len(seg.prior), grid.size))
            np.add.at(dense, (np.arange(len(seg.prior))[:, None], index), weight)
            self.bilinear.append(dense)  # [n, G]
            self.weight.append(samples_per_segment / len(seg.prior) / sigma**2)

    def _residual(self, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        seg, q = self.segments[k], self.basis[k]
        shifted = seg.prior + x[seg.frame, self.shift_col]
        y = np.exp(-self.bilinear[k] @ x[seg.frame, self.node_col :]) / shifted
        mean = float(np.mean(y))
        return (y - q @ (q.T @ y)) / mean, y, mean

    def cost(self, x: np.ndarray) -> float:
        total = 0.0
        for k in range(len(self.segments)):
            total += huber_cost(np.abs(self._residual(k, x)[0]), self.sigma, self.weight[k])
        return total

    def add_to(self, hessian: np.ndarray, gradient: np.ndarray, x: np.ndarray) -> None:
        """Adds the Gauss-Newton terms (IRLS weights, the mean held) to ``hessian`` [U, U] and ``gradient`` [U]."""
        size = x.shape[1]
        for k, seg in enumerate(self.segments):
            r, y, mean = self._residual(k, x)
            q = self.basis[k]
            shifted = seg.prior + x[seg.frame, self.shift_col]
            raw = np.column_stack([-y / shifted, -y[:, None] * self.bilinear[k]])  # d y / d (b, nodes)
            jac = (raw - q @ (q.T @ raw)) / mean
            w = self.weight[k] * huber_weights(np.abs(r), self.sigma)
            cols = seg.frame * size + np.concatenate([[self.shift_col], np.arange(self.node_col, size)])
            hessian[np.ix_(cols, cols)] += jac.T @ (w[:, None] * jac)
            gradient[cols] += jac.T @ (w * r)
