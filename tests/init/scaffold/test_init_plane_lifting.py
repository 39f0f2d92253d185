"""The plane lifting's compiled trimming step against the numpy expression it replaced, bit for bit."""

from __future__ import annotations

import numpy as np

from lhgs.init.scaffold.lifting import _nearest_half


def test_nearest_half_equals_the_numpy_expression():
    rng = np.random.default_rng(0)
    for n in [3, 4, 9, 10, 500, 1001]:
        distance = np.abs(rng.normal(size=n))
        distance[rng.random(n) < 0.1] = 0.5  # ties at the median
        on = rng.random(n) < 0.8
        on[:3] = True
        expected = np.where(on, distance, np.inf) <= np.median(distance[on])
        np.testing.assert_array_equal(_nearest_half(distance, on), expected)
