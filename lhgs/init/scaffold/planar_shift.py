"""The per-frame shift of a depth prior, from the flatness of its planes (no other frame needed).

Adding a constant to z-depth bends every plane that is not seen straight on: the points
(D(u) + b) r(u) of a planar segment with normal n lie on a plane n . X = c only for the
right b. Dividing out the frame's unknown scale alpha, each pixel of segment s gives one
linear equation  n_s . r(u) (D(u) + b) = c_s  in the frame's shift b (prior units) and the
segment's offset c_s. Pooled over segments (each its own c_s) it is a within-group linear
regression of g D on g, with g = n_s . r(u): segments seen nearly straight on have almost no
spread of g and weigh almost nothing, which is exactly where b is unobservable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lhgs.init.huber import huber_weights
from lhgs.init.pairwise_sum import pairwise_sum


@dataclass(frozen=True)
class ShiftConfig:
    # IRLS steps of the Huber fit; 10 settle the weights to well under the noise here.
    iterations: int = 10
    # Every this-many-th plane pixel enters the fit: the unknowns are one shift and one offset
    # per segment, and a quarter of 19,200 pixels (160x120) still averages the 0.5 % pixel noise
    # far below the prior's few-per-cent warp, at a quarter of the cost.
    pixel_step: int = 4
    # Huber threshold on the plane residual, as a share of the segment's plane offset: 1 %
    # is above the per-pixel noise of a prior (0.5 %) and below the bend of a corner or an
    # object that the segmentation left in a wall segment.
    huber_rel: float = 0.01
    # Segments whose std of n . r is below this share of its mean are nearly fronto-parallel:
    # their points fix the shift so weakly that their outliers would dominate it.
    min_ray_spread: float = 0.02
    # A frame's fit is trusted when the pooled spread of n . r, relative to its mean, reaches
    # this; below it the frame has no shift estimate and its pairs place it (the warp alignment
    # leaves its shift free). On the default synthetic priors a frame below 0.1 errs by 6.6 % of
    # its median prior (median; 25 % p90), one of 0.15-0.2 by 2.5 %: the prior's smooth wave
    # bends a plane seen nearly straight on like a shift. 0.12 measured best over four generator
    # seeds (docs/decisions.md); at 0.14 too few frames are held and the alignment drifts.
    min_total_spread: float = 0.12
    # The first frame's fit is trusted from this spread on (about one 20-pixel-wide oblique strip
    # at 160 px): its scale is the metric scale search's unknown, and the search cannot move its
    # shift, so without an estimate it starts at 0, far worse (36 % of the median prior on the
    # 80x60 bedroom of the tests) than a weakly conditioned estimate.
    min_reference_spread: float = 0.05
    # A shift that leaves more than this share of the fitted plane pixels at zero or negative
    # depth contradicts its own prior (an exact plane never does): a mis-segmented or badly
    # warped frame, trusted as if it had no oblique plane. 1 % tolerates stray outlier pixels.
    max_nonpositive_share: float = 0.01

    def validate(self) -> None:
        if (self.iterations < 1 or self.pixel_step < 1 or self.huber_rel <= 0 or self.min_ray_spread < 0
                or min(self.min_total_spread, self.min_reference_spread) <= 0):
            raise ValueError("iterations and pixel_step must be >= 1, huber_rel, min_total_spread and "
                             "min_reference_spread positive, min_ray_spread >= 0")
        if not 0.0 <= self.max_nonpositive_share < 1.0:
            raise ValueError(f"max_nonpositive_share = {self.max_nonpositive_share}: must lie in [0, 1)")


@dataclass
class ShiftFit:
    shift: float  # b, prior units: the prior plus b is proportional to z-depth
    spread: float  # pooled std of n . r over the fitted pixels relative to its mean (0: none)
    consistent: bool  # False: the shift leaves more than max_nonpositive_share of them at depth <= 0
    segments: int  # segments that took part

    def trusted(self, min_spread: float) -> bool:
        """Whether the fit fixes the shift: enough oblique plane pixels and no contradiction."""
        return self.consistent and self.spread >= min_spread


def fit_planar_shift(prior: np.ndarray, labels: np.ndarray, rays: np.ndarray, normals: np.ndarray,
                     cfg: ShiftConfig) -> ShiftFit:
    """Shift b of one frame's prior [P] from its plane segments ``labels`` [P] (-1: none), with
    camera rays [P, 3] (z = 1) and unit prior normals [P, 3] facing the camera."""
    found = oblique_plane_pixels(labels, rays, normals, cfg)
    if found is None:
        return ShiftFit(0.0, 0.0, True, 0)
    pix, g, seg, count = found
    d = prior[pix]
    weights = np.ones(g.size)
    y = g * d
    shift, rel = 0.0, np.empty(g.size)
    for _ in range(cfg.iterations):
        shift = _irls_step(g, y, seg, weights, count, rel)
        weights = huber_weights(rel, cfg.huber_rel)
    consistent = float((d + shift <= 0).mean()) <= cfg.max_nonpositive_share
    return ShiftFit(shift, pooled_spread(g, seg, count), consistent, int(np.unique(seg).size))


def oblique_plane_pixels(labels: np.ndarray, rays: np.ndarray, normals: np.ndarray,
                         cfg: ShiftConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
    """The plane pixels a shift fit uses: (pixel indices [M], g = n_s . r [M], segment [M], segment
    count), every ``pixel_step``-th of the segments whose spread of g reaches ``min_ray_spread``;
    None if there is none. n_s is the segment's mean prior normal (negative g: it faces the camera)."""
    pix = np.flatnonzero(labels >= 0)[:: cfg.pixel_step]
    if pix.size == 0:
        return None
    seg = labels[pix]
    count = int(seg.max()) + 1
    sums = np.stack([np.bincount(seg, normals[pix, k], count) for k in range(3)], axis=1)
    plane_normals = sums / np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-12)
    g = (rays[pix] * plane_normals[seg]).sum(1)
    keep = (relative_spread(g, seg, np.ones(pix.size), count) >= cfg.min_ray_spread)[seg]
    if not keep.any():
        return None
    return pix[keep], g[keep], seg[keep], count


def pooled_spread(g: np.ndarray, seg: np.ndarray, count: int) -> float:
    """The within-segment std of g [M] relative to its mean magnitude: how well the fit is conditioned."""
    return float(np.sqrt((_demean(g, seg, np.ones_like(g), count) ** 2).mean()) / np.abs(g).mean())


def group_mean(x: np.ndarray, seg: np.ndarray, w: np.ndarray, count: int) -> np.ndarray:
    """[count] weighted mean of x [N] per segment."""
    return np.bincount(seg, w * x, count) / np.maximum(np.bincount(seg, w, count), 1e-30)


def _demean(x: np.ndarray, seg: np.ndarray, w: np.ndarray, count: int) -> np.ndarray:
    return x - group_mean(x, seg, w, count)[seg]


def relative_spread(x: np.ndarray, seg: np.ndarray, w: np.ndarray, count: int) -> np.ndarray:
    """[count] std / |mean| of x [N] per segment."""
    mean = group_mean(x, seg, w, count)
    var = group_mean(x * x, seg, w, count) - mean * mean
    return np.sqrt(np.maximum(var, 0.0)) / np.maximum(np.abs(mean), 1e-12)


# One IRLS step compiled as numpy computed it (bincount's in-order group sums, np.sum's pairwise
# tree, the same elementwise operations): its bits, without the step's dozen [N] temporaries.
@numba.njit(cache=True)
def _irls_step(g, y, seg, w, count, rel):
    """The shift of one weighted fit of y = g D [N] on g [N] within segments ``seg`` [N] (weights
    w [N]); writes the pixels' plane residuals relative to their segment's offset to ``rel`` [N]."""
    w_sum, wg_sum, wy_sum = np.zeros(count), np.zeros(count), np.zeros(count)
    for i in range(g.size):
        w_sum[seg[i]] += w[i]
        wg_sum[seg[i]] += w[i] * g[i]
        wy_sum[seg[i]] += w[i] * y[i]
    for s in range(count):
        w_sum[s] = 1e-30 if w_sum[s] < 1e-30 else w_sum[s]
    gx, gy = np.empty(g.size), np.empty(g.size)
    cross, square = np.empty(g.size), np.empty(g.size)
    for i in range(g.size):
        gx[i] = g[i] - wg_sum[seg[i]] / w_sum[seg[i]]
        gy[i] = y[i] - wy_sum[seg[i]] / w_sum[seg[i]]
        cross[i] = w[i] * gx[i] * gy[i]
        square[i] = w[i] * gx[i] * gx[i]
    denominator = pairwise_sum(square)
    shift = -(pairwise_sum(cross) / (1e-30 if 1e-30 > denominator else denominator))
    offset_sum = np.zeros(count)
    for i in range(g.size):
        offset_sum[seg[i]] += w[i] * (y[i] + shift * g[i])
    for i in range(g.size):
        offset = abs(offset_sum[seg[i]] / w_sum[seg[i]])
        rel[i] = abs(gy[i] + shift * gx[i]) / (1e-12 if offset < 1e-12 else offset)  # n . X - c_s per pixel
    return shift
