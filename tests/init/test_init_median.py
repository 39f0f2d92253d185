"""The compiled median gives np.median's value exactly: odd and even sizes, ties, NaN, empty."""

from __future__ import annotations

import numpy as np

from lhgs.init.median import median


def test_equals_numpy_median_exactly():
    rng = np.random.default_rng(0)
    for n in [1, 2, 3, 4, 7, 8, 100, 101, 2048, 3001]:
        for a in (rng.normal(size=n), np.exp(rng.uniform(-30, 30, n)), rng.integers(0, 4, n).astype(np.float64)):
            assert median(a) == np.median(a), n
            assert median(a[::3]) == np.median(a[::3])  # a strided view, as segments' pixels are


def test_nan_and_empty_give_nan_as_numpy_does():
    assert np.isnan(median(np.array([1.0, np.nan, 3.0])))
    assert np.isnan(median(np.zeros(0)))
