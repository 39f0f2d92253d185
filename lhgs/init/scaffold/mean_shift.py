"""Vectorised mean-shift clustering with bin seeding ("efficient mean-shift", Yu et al. 2019).

Seeds start on a coarse grid of bins over a random subsample, all seeds shift together
as one matrix product per iteration, converged seeds closer than the bandwidth merge,
and every point then joins its nearest mode. sklearn's ``MeanShift`` does the same per
seed in Python and is about 100x slower at this size (measured).
Features are expected pre-scaled so that one bandwidth fits every dimension.
"""

from __future__ import annotations

import numba
import numpy as np


def squared_distances(a: np.ndarray, b: np.ndarray, b_squared: np.ndarray | None = None,
                      scale: float = 1.0) -> np.ndarray:
    """[N, F] x [M, F] -> [N, M] squared Euclidean distances times ``scale`` (rounded as a
    multiplication afterwards would be); ``b_squared`` [M] is ``squared_norms(b)``, passed by
    callers that measure against the same ``b`` many times."""
    if b_squared is None:
        b_squared = squared_norms(b)
    products = 2.0 * a @ b.T  # [N, M]; numpy's matrix product, its rounding the reference
    _combine_kernel(squared_norms(a), b_squared, products, products.dtype.type(scale))
    return products


# Compiled: numpy's outer sum, subtraction, clamp and scaling were four passes over [N, M]
# (70 us of a mean-shift iteration's 200 at 40 seeds x 3,000 samples).
@numba.njit(cache=True)
def _combine_kernel(a_squared, b_squared, products, scale):
    """Turns ``products`` [N, M] (2 a . b) in place into max(|a|^2 + |b|^2 - 2 a . b, 0) * scale,
    in their dtype, numpy's order of operations; NaN stays NaN, as in np.maximum."""
    for i in range(products.shape[0]):
        for j in range(products.shape[1]):
            d2 = (a_squared[i] + b_squared[j]) - products[i, j]
            if d2 < 0:
                d2 -= d2  # +0 in d2's dtype
            products[i, j] = d2 * scale


def squared_norms(a: np.ndarray) -> np.ndarray:
    """[N] ``(a * a).sum(1)`` of rows a [N, F], in a's dtype. Compiled for F < 8, where numpy adds
    a row's squares in order (its reduction over a short inner axis, nine times slower here);
    wider rows go to numpy, which sums them pairwise."""
    if a.shape[1] >= 8:
        return (a * a).sum(1)
    out = np.empty(len(a), a.dtype)
    _squared_norms_kernel(np.ascontiguousarray(a), out)
    return out


@numba.njit(cache=True)
def _squared_norms_kernel(a, out):
    """Writes ``out`` [N] = the in-order sum of squares of each row of a [N, F]."""
    for i in range(a.shape[0]):
        total = a[i, 0] * a[i, 0]
        for j in range(1, a.shape[1]):
            total += a[i, j] * a[i, j]
        out[i] = total


def bin_seeds(samples: np.ndarray, bin_size: float, min_count: int) -> np.ndarray:
    """Centres [M, F] of the grid bins (side ``bin_size``) holding at least ``min_count`` samples [S, F]."""
    keys = np.floor(samples / bin_size).astype(np.int64)
    # np.unique(keys, axis=0) in its order (rows lexicographic), from a lexsort: 20 times faster
    # than its sort of structured rows at 3,000 samples.
    ordered = keys[np.lexsort(keys.T[::-1])]
    first = np.ones(len(ordered), bool)  # [S] the first row of each distinct bin
    first[1:] = (ordered[1:] != ordered[:-1]).any(1)
    starts = np.flatnonzero(first)
    bins, counts = ordered[starts], np.diff(np.r_[starts, len(keys)])
    return ((bins[counts >= min_count] + 0.5) * bin_size).astype(samples.dtype)


def mean_shift_modes(samples: np.ndarray, bandwidth: float, iterations: int, min_bin_count: int,
                     min_support: int) -> np.ndarray:
    """Modes [M, F] of the Gaussian-kernel density of ``samples`` [S, F].

    A mode survives when at least ``min_support`` samples lie within one bandwidth of it;
    modes are ordered by that support, largest first.
    """
    seeds = bin_seeds(samples, bandwidth, min_bin_count)
    if len(seeds) == 0:
        return seeds
    samples_squared = squared_norms(samples)  # [S], the same in every iteration
    inv_two_h2 = 1.0 / (2.0 * bandwidth * bandwidth)
    for _ in range(iterations):
        # exp(-d2 / 2h^2) in place (x * -c rounds as -(x * c)).
        weights = squared_distances(seeds, samples, samples_squared, -inv_two_h2)  # [M, S]
        np.exp(weights, out=weights)
        seeds = (weights @ samples) / np.maximum(weights.sum(1, keepdims=True), 1e-12)
    h2 = bandwidth * bandwidth
    support = (squared_distances(seeds, samples, samples_squared) <= h2).sum(1)
    order = np.argsort(-support, kind="stable")
    order = order[support[order] >= min_support]
    close = squared_distances(seeds[order], seeds[order]) <= h2  # [K, K], once: the greedy merge only reads it
    kept: list[int] = []
    for k in range(len(order)):
        if not close[k, kept].any():
            kept.append(k)
    return seeds[order[kept]]


def assign_to_modes(features: np.ndarray, modes: np.ndarray, max_distance: float) -> np.ndarray:
    """Index [N] of the nearest mode [M, F] of each feature [N, F]; -1 beyond ``max_distance``."""
    if len(modes) == 0:
        return np.full(len(features), -1, dtype=np.int64)
    d2 = squared_distances(features, modes)
    labels = np.empty(len(features), np.int64)
    # The bound in d2's dtype: numpy compares an array with a Python float in the array's dtype.
    _nearest_kernel(d2, d2.dtype.type(max_distance * max_distance), labels)
    return labels


# Compiled: numpy's argmin along rows of a few modes, then a gather and a mask: 8 ms a run.
@numba.njit(cache=True)
def _nearest_kernel(d2, max_d2, labels):
    """Writes ``labels`` [N]: per row of d2 [N, M], the column of its first minimum (of its first
    NaN if any, as numpy's argmin), -1 where that value exceeds ``max_d2``."""
    for i in range(d2.shape[0]):
        best = 0
        for j in range(1, d2.shape[1]):
            if np.isnan(d2[i, best]):
                break
            if d2[i, j] < d2[i, best] or np.isnan(d2[i, j]):
                best = j
        labels[i] = -1 if d2[i, best] > max_d2 else best
