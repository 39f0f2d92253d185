"""The per-frame shift of an inverse-depth prior, from its planes and their prior normals, and
the depth-space prior the rest of the scaffold works on.

An inverse-space prior is p = a / z + b (``prior_depth_space = "inverse"``). A plane n . X = c
seen along the camera rays r(u) (z = 1) has 1/z = (n . r) / c, so on the pixels of segment s

    p(u) = k_s g(u) + b,    g(u) = n_s . r(u),  k_s = a / c_s,

a line in g with a slope of its own per segment and one intercept b per frame: a within-group
regression again, like the depth-space planar shift, but where the depth space reads the shift
off a plane's bend, the inverse space reads it off the intercept of a straight line. Segments
seen straight on have no spread of g and cannot place b, so the same spread guards apply
(``planar_shift.ShiftConfig``).

With b found, z is proportional to 1 / (p - b): a depth-space prior whose only unknown is the
frame's scale, which the scaffold then treats like any depth prior (its own shift estimate
there comes out near 0 and absorbs what b's estimate missed). Pixels with p <= b have no depth
(the inverse map's failure mode) and are left out as non-positive prior pixels. Without a
trusted shift (no oblique plane, no normal prior) b is taken as 0, the relative-depth
networks' own convention: the proxy 1 / p is then off by a non-affine bend the warp alignment
partly absorbs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhgs.data.prior_depth import to_depth
from lhgs.init.huber import huber_weights
from lhgs.init.scaffold.planar_shift import ShiftConfig, ShiftFit, group_mean, oblique_plane_pixels, pooled_spread
from lhgs.init.scaffold.segmentation import Segmentation, SegmentationConfig, segment_planes


@dataclass
class InverseConversion:
    depth: np.ndarray  # [P] depth-space prior, proportional to z where valid, 0 elsewhere
    shift: float  # b (prior units), 0 without a trusted fit
    trusted: bool  # whether b came from the frame's planes
    invalid_pixels: int  # pixels with p > 0 but p <= b: no depth
    segmentation: Segmentation | None = None  # the planes found on the b = 0 proxy (None: no normals)


def fit_inverse_shift(prior: np.ndarray, labels: np.ndarray, rays: np.ndarray, normals: np.ndarray,
                      cfg: ShiftConfig) -> ShiftFit:
    """Intercept b of one frame's inverse prior [P] on its plane segments ``labels`` [P] (-1: none),
    with camera rays [P, 3] (z = 1) and unit prior normals [P, 3] facing the camera."""
    found = oblique_plane_pixels(labels, rays, normals, cfg)
    if found is None:
        return ShiftFit(0.0, 0.0, True, 0)
    pix, g, seg, count = found
    p = prior[pix]
    weights, shift = np.ones(g.size), 0.0
    for _ in range(cfg.iterations):
        shift, slopes = _weighted_fit(g, p, seg, weights, count)
        level = np.abs(slopes[seg] * group_mean(g, seg, weights, count)[seg])  # a / z at the segment's mean
        weights = huber_weights(np.abs(p - shift - slopes[seg] * g) / np.maximum(level, 1e-12), cfg.huber_rel)
    consistent = float((p - shift <= 0).mean()) <= cfg.max_nonpositive_share
    return ShiftFit(shift, pooled_spread(g, seg, count), consistent, int(np.unique(seg).size))


def inverse_to_depth(prior: np.ndarray, rays: np.ndarray, normals: np.ndarray | None, segmentation: SegmentationConfig,
                     cfg: ShiftConfig, min_spread: float) -> InverseConversion:
    """The depth-space prior [P] of an inverse prior [P]; ``normals`` None: no planes, b = 0."""
    positive = prior > 0
    shift, trusted, seg = 0.0, False, None
    if normals is not None and positive.any():
        # Segments of the b = 0 proxy: segmentation leans on the normals, which b does not touch,
        # so the scaffold keeps them for the converted prior too.
        proxy = to_depth(prior, 1.0, 0.0, "inverse")[0]
        seg = segment_planes(rays * proxy[:, None], normals, positive, segmentation)
        fit = fit_inverse_shift(prior, seg.labels, rays, normals, cfg)
        if fit.trusted(min_spread):
            shift, trusted = fit.shift, True
    depth, mapped = to_depth(prior, 1.0, shift, "inverse")
    valid = positive & mapped
    depth = np.where(valid, depth, 0.0)
    return InverseConversion(depth, shift, trusted, int((positive & ~valid).sum()), seg)


def _weighted_fit(g: np.ndarray, p: np.ndarray, seg: np.ndarray, w: np.ndarray, count: int) -> tuple[float, np.ndarray]:
    """(b, slopes [count]) minimising sum w (p - b - k_s g)^2 in closed form."""
    W, G1, G2 = (np.bincount(seg, w * x, count) for x in (np.ones_like(g), g, g * g))
    P, GP = np.bincount(seg, w * p, count), np.bincount(seg, w * g * p, count)
    G2 = np.maximum(G2, 1e-30)
    shift = float((P - G1 * GP / G2).sum() / max(float((W - G1 * G1 / G2).sum()), 1e-30))
    return shift, (GP - shift * G1) / G2

