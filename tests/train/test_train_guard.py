"""The loss guard: one check of the sum on the fast path, the failing term named otherwise."""

from __future__ import annotations

import pytest
import torch

from lhgs.train.guard import NonFiniteError, check_loss


def _terms(**values):
    return {name: torch.tensor(value) for name, value in values.items()}


def test_finite_terms_pass():
    terms = _terms(photometric=0.3, flatness=0.01)
    check_loss(7, sum(terms.values()), terms)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_term_is_named(bad):
    terms = _terms(photometric=0.3, depth_normal=bad, flatness=0.01)
    with pytest.raises(NonFiniteError) as err:
        check_loss(3, sum(terms.values()), terms)
    assert (err.value.step, err.value.tensor) == (3, "loss.depth_normal")


def test_opposite_infinities_are_named_not_summed_away():
    terms = _terms(a=float("inf"), b=-float("inf"))  # their sum is NaN: still caught, the first named
    with pytest.raises(NonFiniteError) as err:
        check_loss(0, sum(terms.values()), terms)
    assert err.value.tensor == "loss.a"


def test_finite_terms_that_overflow_name_the_sum():
    terms = _terms(a=3e38, b=3e38)  # float32: each finite, the sum inf
    with pytest.raises(NonFiniteError) as err:
        check_loss(5, sum(terms.values()), terms)
    assert err.value.tensor == "loss" and "overflowed" in str(err.value)
