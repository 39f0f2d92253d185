"""Pixel masks and masked reductions shared by the geometric terms.

The rendered depth and normals are normalised by the accumulated opacity, so where little
or nothing was rendered they say nothing about the surface; the geometric terms therefore
average only over covered pixels. Every reduction here is finite on an empty mask.
"""

from __future__ import annotations

import torch
from torch import Tensor

# Accumulated opacity above which a pixel counts as covered: the surface then accounts for
# most of the pixel, so its expected depth and normal describe that surface rather than a
# few faint Gaussians (the normalisation by alpha makes those look just as confident).
COVERAGE_ALPHA = 0.5


def covered(alphas: Tensor, min_alpha: float) -> Tensor:
    """Pixels [C, H, W] (bool) whose accumulated opacity (alphas [C, H, W, 1]) exceeds ``min_alpha``."""
    return alphas[..., 0] > min_alpha


def nonzero_vectors(vectors: Tensor) -> Tensor:
    """Pixels [C, H, W] (bool) where a map [C, H, W, K] is not all zero (a prior's 'no estimate')."""
    return vectors.abs().amax(dim=-1) > 0


def forward_differences(values: Tensor) -> tuple[Tensor, Tensor]:
    """v(x+1, y) - v(x, y) [C, H, W-1, ...] and v(x, y+1) - v(x, y) [C, H-1, W, ...] of a map [C, H, W, ...]."""
    return values[:, :, 1:] - values[:, :, :-1], values[:, 1:] - values[:, :-1]


def pair_masks(mask: Tensor) -> tuple[Tensor, Tensor]:
    """Pairs of forward_differences whose two pixels are both in ``mask`` [C, H, W]: x [C, H, W-1], y [C, H-1, W]."""
    return mask[:, :, 1:] & mask[:, :, :-1], mask[:, 1:] & mask[:, :-1]


def masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``values`` where ``mask`` (same shape); 0 that still carries the graph on an empty mask.

    ``where`` rather than a product, so a non-finite value outside the mask cannot reach the sum.
    """
    total = torch.where(mask, values, torch.zeros_like(values)).sum()
    return total / mask.sum().clamp_min(1)
