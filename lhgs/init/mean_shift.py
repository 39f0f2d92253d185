"""Vectorised mean-shift clustering with bin seeding ("efficient mean-shift", Yu et al. 2019).

Seeds start on a coarse grid of bins over a random subsample, all seeds shift together
as one matrix product per iteration, converged seeds closer than the bandwidth merge,
and every point then joins its nearest mode. sklearn's ``MeanShift`` does the same per
seed in Python and is about 100x slower at this size (DEPENDENCY_NOTES).
Features are expected pre-scaled so that one bandwidth fits every dimension.
"""

from __future__ import annotations

import numpy as np


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[N, F] x [M, F] -> [N, M] squared Euclidean distances."""
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.maximum(d2, 0.0)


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


def mean_shift_modes(samples: np.ndarray, bandwidth: float, iterations: int, min_bin_count: int, min_support: int) -> np.ndarray:
    """Modes [M, F] of the Gaussian-kernel density of ``samples`` [S, F].

    A mode survives when at least ``min_support`` samples lie within one bandwidth of it;
    modes are ordered by that support, largest first.
    """
    seeds = bin_seeds(samples, bandwidth, min_bin_count)
    if len(seeds) == 0:
        return seeds
    inv_two_h2 = 1.0 / (2.0 * bandwidth * bandwidth)
    for _ in range(iterations):
        weights = np.exp(-squared_distances(seeds, samples) * inv_two_h2)  # [M, S]
        seeds = (weights @ samples) / np.maximum(weights.sum(1, keepdims=True), 1e-12)
    h2 = bandwidth * bandwidth
    support = (squared_distances(seeds, samples) <= h2).sum(1)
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
    labels = d2.argmin(1)
    labels[d2[np.arange(len(features)), labels] > max_distance * max_distance] = -1
    return labels
