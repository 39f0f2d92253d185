"""The Huber loss of the robust fits: its cost and its IRLS weights."""

from __future__ import annotations

import numpy as np


def huber_cost(residual: np.ndarray, k: float, weights: np.ndarray | float = 1.0) -> float:
    """Sum of ``weights`` [N] times the Huber cost of residual magnitudes [N] (>= 0) at threshold ``k``:
    quadratic up to k, linear beyond."""
    return float(np.sum(weights * np.where(residual <= k, 0.5 * residual**2, k * residual - 0.5 * k**2)))


def huber_weights(residual: np.ndarray, k: float) -> np.ndarray:
    """[N] IRLS weights of the Huber loss for residual magnitudes [N] (>= 0): 1 up to ``k``, k / r beyond."""
    return np.minimum(1.0, k / np.maximum(residual, 1e-12))
