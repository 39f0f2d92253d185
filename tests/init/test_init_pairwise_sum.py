"""The compiled pairwise sum gives numpy's sum to the bit, at every block shape of its tree."""

from __future__ import annotations

import numpy as np

from lhgs.init.pairwise_sum import pairwise_sum


def test_equals_numpy_sum_bit_for_bit():
    rng = np.random.default_rng(0)
    # below 8 (in order), within one 128 block (8 partial sums and a tail), and split in halves
    sizes = [0, 1, 7, 8, 9, 15, 16, 127, 128, 129, 255, 256, 1000, 4097, 20011]
    for n in sizes:
        a = rng.normal(size=n) * np.exp(rng.uniform(-20, 20, n))  # wide magnitudes: order shows
        assert pairwise_sum(a) == np.sum(a), n


def test_differs_from_an_in_order_sum_where_the_tree_matters():
    rng = np.random.default_rng(1)
    a = rng.normal(size=5000) * np.exp(rng.uniform(-20, 20, 5000))
    in_order = 0.0
    for v in a:
        in_order += v
    assert pairwise_sum(a) == np.sum(a) != in_order
