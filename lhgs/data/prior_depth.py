"""The two spaces a monocular depth prior may live in (``prior_depth_space`` in
transforms.json), and the per-frame affine map that relates a prior to depth in each.

- ``depth``: prior = a * z + b (larger = farther), z the camera z-depth in metres.
- ``inverse``: prior = a / z + b (larger = nearer), as relative-depth networks such as Depth
  Anything output (affine-invariant disparity).

Inverting the map gives z = (prior - b) / a, or z = a / (prior - b). Its failure mode in the
inverse space: where prior <= b (a shift fitted or guessed too large, or a prior that is 0 or
negative on far or textureless pixels), 1/z would be <= 0 and there is no depth; those pixels
are returned invalid, never as a negative, infinite or huge depth.
"""

from __future__ import annotations

import numpy as np

SPACES = ("depth", "inverse")
DEFAULT_SPACE = "depth"


def affine_target(depth_m: np.ndarray, space: str) -> np.ndarray:
    """What the prior is affine in: z (``depth``) or 1/z (``inverse``) of depths in metres (> 0)."""
    _check(space)
    return depth_m if space == "depth" else 1.0 / depth_m


def fit_affine(prior: np.ndarray, depth_m: np.ndarray, space: str, mask: np.ndarray) -> tuple[float, float]:
    """Least-squares (a, b) of prior ~ a * affine_target(depth) + b over ``mask`` (same shape)."""
    x = affine_target(depth_m[mask].astype(np.float64), space)
    y = prior[mask].astype(np.float64)
    A = np.stack([x, np.ones_like(x)], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(a), float(b)


def to_depth(prior: np.ndarray, scale: float, shift: float, space: str) -> tuple[np.ndarray, np.ndarray]:
    """(depth in metres, valid mask) from a prior and its affine map (a, b): 0 where invalid."""
    _check(space)
    p = prior.astype(np.float64) - shift
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = p / scale if space == "depth" else scale / p
    valid = np.isfinite(depth) & (depth > 0)
    return np.where(valid, depth, 0.0), valid


def _check(space: str) -> None:
    if space not in SPACES:
        raise ValueError(f"prior_depth_space = {space!r}: must be one of {', '.join(SPACES)}")
