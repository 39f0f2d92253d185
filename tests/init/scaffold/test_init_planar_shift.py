"""The planar shift's compiled IRLS step gives the numpy formulation's shift and residuals to the bit."""

from __future__ import annotations

import numpy as np

from lhgs.init.huber import huber_weights
from lhgs.init.scaffold.planar_shift import _irls_step


def _numpy_step(g: np.ndarray, y: np.ndarray, seg: np.ndarray, w: np.ndarray, count: int) -> tuple[float, np.ndarray]:
    """The reference: the within-segment regression of y on g as bincounts and numpy sums."""

    def group_mean(x):
        return np.bincount(seg, w * x, count) / np.maximum(np.bincount(seg, w, count), 1e-30)

    gx, gy = g - group_mean(g)[seg], y - group_mean(y)[seg]
    shift = -float((w * gx * gy).sum() / max((w * gx * gx).sum(), 1e-30))
    offset = np.abs(group_mean(y + shift * g))[seg]
    return shift, np.abs(gy + shift * gx) / np.maximum(offset, 1e-12)


def test_irls_step_equals_numpy_bit_for_bit():
    rng = np.random.default_rng(0)
    n, count = 3000, 9
    seg = rng.integers(0, count, n)
    seg[seg == 4] = 5  # an empty segment: its weight sum is clamped
    g = -rng.uniform(0.5, 1.5, n)
    y = g * (rng.uniform(1.0, 4.0, n) + 0.3)
    w = np.ones(n)
    for _ in range(3):  # the steps of an IRLS, with non-trivial weights after the first
        shift, rel = _numpy_step(g, y, seg, w, count)
        out = np.empty(n)
        assert _irls_step(g, y, seg, w, count, out) == shift
        np.testing.assert_array_equal(out, rel)
        w = huber_weights(rel, 0.01)
