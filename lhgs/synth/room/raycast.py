"""Closest-hit and any-hit queries of ray bundles against a list of primitives."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lhgs.synth.room.primitives import Primitive

# Directions components closer to zero than this are nudged to it (keeping their sign), so
# 1 / d stays finite and slab tests never see 0 * inf.
_TINY = np.float32(1e-12)


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """Directions [3, N] -> 1 / d [3, N] with near-zero components nudged away from zero."""
    nudged = np.where(np.abs(d) < _TINY, np.where(d < 0, -_TINY, _TINY), d)
    return (1.0 / nudged).astype(np.float32)


def closest_hit(prims: Sequence[Primitive], o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays o, d [3, N] -> (t [N] of the nearest hit, inf on a miss; index into prims [N], -1 on a miss)."""
    inv_d = safe_inverse(d)
    best_t = np.full(o.shape[1], np.inf, dtype=np.float32)
    best_id = np.full(o.shape[1], -1, dtype=np.int32)
    for i, prim in enumerate(prims):
        t = prim.hit_t(o, d, inv_d)
        closer = t < best_t
        best_t[closer] = t[closer]
        best_id[closer] = i
    return best_t, best_id


def occluded(prims: Sequence[Primitive], o: np.ndarray, d: np.ndarray, t_max: float) -> np.ndarray:
    """Rays o, d [3, N] -> [N] bool: whether any primitive is hit before parameter t_max."""
    inv_d = safe_inverse(d)
    blocked = np.zeros(o.shape[1], dtype=bool)
    for prim in prims:
        blocked |= prim.hit_t(o, d, inv_d) < t_max
    return blocked
