"""Robust scale-and-shift fit of a depth prior to reference depths.

The scaffold aligns each frame's affine-only depth prior to the depths of the points it
already holds, projected into that frame (docs/paper.md §1, steps 1 and 3). The paper fits
by gradient descent on a masked L1 loss; this module reaches the same L1 optimum by
iteratively reweighted least squares (IRLS), which needs no learning rate and converges
in a few closed-form 2x2 solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhgs.config import require_non_negative, require_positive


@dataclass(frozen=True)
class AlignmentConfig:
    # IRLS steps from the start point towards the L1 optimum; 20 brings the fit within
    # 1e-4 relative of the exact answer with 30 % gross outliers (tests/init/scaffold/test_init_alignment.py).
    iterations: int = 20
    # Fewer overlapping pixels than this share of the frame's valid prior pixels gives too
    # little evidence for a fit: the frame keeps the previous frame's scale and shift.
    min_overlap_fraction: float = 0.02
    # Below this spread of the prior over the fitted pixels (std / mean) scale and shift
    # cannot be told apart: a constant prior, or a wall seen straight on, whose few per cent of
    # depth variation a monocular prior's smooth few-per-cent distortion swamps. Such a fit is
    # singular and only the shift is fitted.
    min_relative_spread: float = 0.02

    def validate(self) -> None:
        require_non_negative(self, "iterations")
        if not 0.0 <= self.min_overlap_fraction <= 1.0:
            raise ValueError(f"min_overlap_fraction = {self.min_overlap_fraction}: must lie in [0, 1]")
        require_positive(self, "min_relative_spread")


def is_singular(prior: np.ndarray, min_relative_spread: float) -> bool:
    """Whether prior values [N] are too uniform to separate a scale from a shift."""
    if prior.size < 2:
        return True
    return float(np.std(prior)) <= min_relative_spread * (float(np.mean(np.abs(prior))) + 1e-12)


def fit_least_squares(prior: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None) -> tuple[float, float]:
    """Closed-form (weighted) least-squares scale and shift with scale * prior + shift ~ target.

    prior, target, weights: [N]. The caller checks singularity first.
    """
    w = np.ones_like(prior) if weights is None else weights
    sw = w.sum()
    mean_p = (w * prior).sum() / sw
    mean_t = (w * target).sum() / sw
    dp = prior - mean_p
    var = (w * dp * dp).sum()
    scale = (w * dp * (target - mean_t)).sum() / var
    return float(scale), float(mean_t - scale * mean_p)


def fit_l1(prior: np.ndarray, target: np.ndarray, start: tuple[float, float], iterations: int) -> tuple[float, float]:
    """Scale and shift minimising sum |scale * prior + shift - target| (IRLS from ``start``).

    prior, target: [N] float, depth units. Residuals below a floor of 1e-6 of the median
    target get a capped weight, which keeps the weighted system well-posed once most
    residuals vanish (exact inliers).
    """
    scale, shift = start
    floor = 1e-6 * max(float(np.median(np.abs(target))), 1e-12)
    for _ in range(iterations):
        residual = np.abs(scale * prior + shift - target)
        weights = 1.0 / np.maximum(residual, floor)
        scale, shift = fit_least_squares(prior, target, weights)
    return scale, shift


def fit_l1_shift(prior: np.ndarray, target: np.ndarray, scale: float) -> float:
    """Shift minimising sum |scale * prior + shift - target| for a fixed scale: the median residual.

    The fallback when the prior spans too little to fix a scale: one parameter, always well-posed.
    """
    return float(np.median(target - scale * prior))
