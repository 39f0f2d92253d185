"""The compiled pair term of the warp alignment: its residuals and Gauss-Newton terms agree with
the array formulation they replaced, and its gradient with finite differences of its cost."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.huber import huber_weights
from lhgs.init.scaffold.warp.pairs import PairTerm
from lhgs.init.scaffold.warp.unknowns import CENTRE, HEAD, LOG_SCALE, SHIFT

F, G, N = 5, 12, 400  # frames, warp nodes, samples
SIZE = HEAD + G


def _term(rng) -> PairTerm:
    """A pair term over random samples of plausible magnitudes (bypassing the rows it is built from)."""
    term = object.__new__(PairTerm)
    term.fi = rng.integers(0, F - 1, N)
    term.fj = term.fi + 1
    term.q = rng.uniform(0.9, 1.0, N)
    term.d_i, term.d_j = rng.uniform(1.0, 3.0, N), rng.uniform(1.0, 3.0, N)
    term.tz = rng.normal(0.0, 0.05, N)
    axis = rng.normal(size=(N, 3))
    term.axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    term.prior_jac = rng.normal(0.0, 0.5, (N, 3))
    term.start = rng.normal(0.0, 0.01, (F, 3))
    term.index_i, term.index_j = rng.integers(0, G, (N, 4)), rng.integers(0, G, (N, 4))
    term.bil_i, term.bil_j = rng.dirichlet(np.ones(4), N), rng.dirichlet(np.ones(4), N)
    term.weight = rng.uniform(0.5, 2.0, N) / 0.007**2
    term.huber = 0.007
    return term


def _x(rng) -> np.ndarray:
    """[F, SIZE] unknowns that leave the samples near consistency (residuals of a few per cent)."""
    x = np.zeros((F, SIZE))
    x[:, LOG_SCALE] = rng.normal(0.0, 0.02, F)
    x[:, SHIFT] = rng.normal(0.0, 0.05, F)
    x[:, CENTRE] = rng.normal(0.0, 0.01, (F, 3))
    x[:, HEAD:] = rng.normal(0.0, 0.01, (F, G))
    return x


def _reference(t: PairTerm, x: np.ndarray):
    """The array formulation the compiled kernels replaced: (residuals [N], columns and values [N, 18])."""
    moved = x[t.fi, CENTRE] - x[t.fj, CENTRE]
    warp_i = np.exp((t.bil_i * x[t.fi[:, None], HEAD + t.index_i]).sum(1))
    carried = t.q * np.exp(x[t.fi, LOG_SCALE]) * warp_i * (t.d_i + x[t.fi, SHIFT])
    total = carried + t.tz + (t.axis * moved).sum(1)
    warp_j = np.exp((t.bil_j * x[t.fj[:, None], HEAD + t.index_j]).sum(1))
    prior_j = t.d_j + (t.prior_jac * (moved - (t.start[t.fi] - t.start[t.fj]))).sum(1) + x[t.fj, SHIFT]
    r = np.log(total) - np.log(np.exp(x[t.fj, LOG_SCALE]) * warp_j * prior_j)
    share = carried / total
    d_centre = t.axis / total[:, None] - t.prior_jac / prior_j[:, None]
    bi, bj = t.fi * SIZE, t.fj * SIZE
    centre = np.arange(CENTRE.start, CENTRE.stop)
    cols = np.concatenate([(bi + LOG_SCALE)[:, None], (bi + SHIFT)[:, None], bi[:, None] + centre,
                           bi[:, None] + HEAD + t.index_i, (bj + LOG_SCALE)[:, None], (bj + SHIFT)[:, None],
                           bj[:, None] + centre, bj[:, None] + HEAD + t.index_j], 1)
    vals = np.concatenate([share[:, None], (share / (t.d_i + x[t.fi, SHIFT]))[:, None], d_centre,
                           share[:, None] * t.bil_i, -np.ones((N, 1)), (-1.0 / prior_j)[:, None], -d_centre, -t.bil_j],
                          1)
    return r, cols, vals


def test_compiled_terms_match_the_array_formulation():
    rng = np.random.default_rng(0)
    term, x = _term(rng), _x(rng)
    r, cols, vals = _reference(term, x)
    np.testing.assert_allclose(term.residuals(x), r, rtol=0, atol=1e-13)
    hessian, gradient = np.zeros((F * SIZE, F * SIZE)), np.zeros(F * SIZE)
    term.add_to(hessian, gradient, x)
    robust = term.weight * huber_weights(np.abs(r), term.huber)
    expect_h, expect_g = np.zeros_like(hessian), np.zeros_like(gradient)
    for n in range(N):
        np.add.at(expect_g, cols[n], robust[n] * vals[n] * r[n])
        np.add.at(expect_h, (cols[n][:, None], cols[n][None, :]), robust[n] * np.outer(vals[n], vals[n]))
    np.testing.assert_allclose(hessian, expect_h, rtol=1e-12, atol=1e-9 * np.abs(expect_h).max())
    np.testing.assert_allclose(gradient, expect_g, rtol=1e-12, atol=1e-9 * np.abs(expect_g).max())


def test_gradient_is_that_of_the_cost():
    # Residuals under the Huber threshold: the cost is 0.5 sum w r^2, whose gradient the
    # Gauss-Newton term gives exactly.
    rng = np.random.default_rng(1)
    term = _term(rng)
    term.huber = 1.0  # every residual in the quadratic part
    x = _x(rng)
    gradient = np.zeros(F * SIZE)
    term.add_to(np.zeros((F * SIZE, F * SIZE)), gradient, x)
    eps = 1e-6
    for index in [SIZE + LOG_SCALE, SIZE + SHIFT, 2 * SIZE + CENTRE.start + 1, 3 * SIZE + HEAD + 4]:
        step = np.zeros(F * SIZE)
        step[index] = eps
        numeric = (term.cost(x + step.reshape(x.shape)) - term.cost(x - step.reshape(x.shape))) / (2 * eps)
        assert numeric == pytest.approx(gradient[index], rel=1e-5)


def test_a_sample_without_a_positive_depth_adds_nothing():
    rng = np.random.default_rng(2)
    term, x = _term(rng), _x(rng)
    term.tz[0] = -100.0  # frame i's depth carried behind frame j
    assert term.residuals(x)[0] == 10.0 * term.huber
    hessian, gradient = np.zeros((F * SIZE, F * SIZE)), np.zeros(F * SIZE)
    term.add_to(hessian, gradient, x)
    term.weight[0] = 0.0  # the same terms without sample 0
    without_h, without_g = np.zeros_like(hessian), np.zeros_like(gradient)
    term.add_to(without_h, without_g, x)
    assert np.array_equal(hessian, without_h) and np.array_equal(gradient, without_g)
