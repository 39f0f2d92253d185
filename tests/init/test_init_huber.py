"""The Huber loss: known values of its cost and IRLS weights on both sides of the threshold."""

from __future__ import annotations

import numpy as np

from lhgs.init.huber import huber_cost, huber_weights


def test_cost_is_quadratic_then_linear_and_continuous():
    r = np.array([0.0, 0.5, 1.0, 3.0])
    # 0, 0.125, 0.5 (the two branches meet at k = 1), 1 * 3 - 0.5
    assert huber_cost(r, 1.0) == 0.0 + 0.125 + 0.5 + 2.5
    assert huber_cost(r, 1.0, np.array([1.0, 2.0, 0.0, 1.0])) == 0.25 + 2.5


def test_weights_are_one_inside_and_k_over_r_outside():
    np.testing.assert_array_equal(huber_weights(np.array([0.0, 0.5, 2.0, 4.0]), 1.0), [1.0, 1.0, 0.5, 0.25])
