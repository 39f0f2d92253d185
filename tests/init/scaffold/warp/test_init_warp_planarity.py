"""The plane flatness term: zero on an exact plane under any scale, positive once a warp bends it,
a Gauss-Newton gradient that matches the cost's finite differences, and the compiled pass over
all segments agreeing with the per-segment numpy formulation."""

from __future__ import annotations

import numpy as np

from lhgs.init.huber import huber_cost, huber_weights
from lhgs.init.scaffold.warp.field import WarpGrid
from lhgs.init.scaffold.warp.planarity import Planarity, PlaneSamples

GRID = WarpGrid(4, 3, (-0.8, 0.8, -0.6, 0.6))
SIZE = 2 + GRID.size  # per frame: an unused column, the shift, the nodes


def _oblique_wall(n: int = 400) -> PlaneSamples:
    """Prior (exact depth) of a wall n . X = -2 seen obliquely, at random image positions."""
    rng = np.random.default_rng(0)
    xy = rng.uniform([-0.8, -0.6], [0.8, 0.6], size=(n, 2))
    normal = np.array([0.4, 0.1, -0.9]) / np.linalg.norm([0.4, 0.1, -0.9])
    rays = np.column_stack([xy, np.ones(n)])
    return PlaneSamples(0, -2.0 / (rays @ normal), xy)


def _term(segment: PlaneSamples) -> Planarity:
    return Planarity([segment], [GRID], sigma=0.005, samples_per_segment=30.0, shift_col=1, node_col=2)


def test_an_exact_plane_costs_nothing_and_a_warp_or_shift_bends_it():
    wall = _oblique_wall()
    term = _term(wall)
    assert term.cost(np.zeros((1, SIZE))) < 1e-20
    scaled = PlaneSamples(0, 3.0 * wall.prior, wall.xy)  # scale-free: the same plane
    assert _term(scaled).cost(np.zeros((1, SIZE))) < 1e-20
    warped = np.zeros((1, SIZE))
    warped[0, 2:] = 0.02 * np.cos(np.arange(GRID.size))
    shifted = np.zeros((1, SIZE))
    shifted[0, 1] = 0.2
    assert term.cost(warped) > 1.0 and term.cost(shifted) > 1.0


def test_gradient_matches_finite_differences():
    term = _term(_oblique_wall())
    x = np.zeros((1, SIZE))
    x[0, 2:] = 1e-4 * np.sin(np.arange(GRID.size))  # inside the Huber threshold: a quadratic cost
    hessian, gradient = np.zeros((SIZE, SIZE)), np.zeros(SIZE)
    term.add_to(hessian, gradient, x)
    for col in range(1, SIZE):
        step = np.zeros((1, SIZE))
        step[0, col] = 1e-7
        numeric = (term.cost(x + step) - term.cost(x - step)) / 2e-7
        assert abs(numeric - gradient[col]) <= 1e-3 * max(1.0, abs(gradient[col]))
    assert np.all(np.linalg.eigvalsh(hessian[1:, 1:]) > -1e-9)


def _numpy_terms(segments: list[PlaneSamples], grids: list[WarpGrid], x: np.ndarray, sigma: float, shift_col: int,
                 node_col: int) -> tuple[float, np.ndarray, np.ndarray]:
    """The reference: cost, Gauss-Newton hessian and gradient segment by segment, with dense
    bilinear matrices and the projection off span(x, y, 1) as matrix products."""
    size = x.shape[1]
    cost, hessian, gradient = 0.0, np.zeros((x.size, x.size)), np.zeros(x.size)
    for seg in segments:
        n, grid = len(seg.prior), grids[seg.frame]
        q = np.linalg.qr(np.column_stack([seg.xy, np.ones(n)]))[0]
        index, weight = grid.bilinear(seg.xy)
        dense = np.zeros((n, grid.size))
        np.add.at(dense, (np.arange(n)[:, None], index), weight)
        shifted = seg.prior + x[seg.frame, shift_col]
        y = np.exp(-dense @ x[seg.frame, node_col:]) / shifted
        r = (y - q @ (q.T @ y)) / y.mean()
        share = 30.0 / n / sigma**2
        cost += huber_cost(np.abs(r), sigma, share)
        raw = np.column_stack([-y / shifted, -y[:, None] * dense])
        jac = (raw - q @ (q.T @ raw)) / y.mean()
        w = share * huber_weights(np.abs(r), sigma)
        cols = seg.frame * size + np.concatenate([[shift_col], np.arange(node_col, size)])
        hessian[np.ix_(cols, cols)] += jac.T @ (w[:, None] * jac)
        gradient[cols] += jac.T @ (w * r)
    return cost, hessian, gradient


def test_compiled_pass_agrees_with_the_numpy_formulation():
    rng = np.random.default_rng(3)
    grids = [GRID, WarpGrid(4, 3, (-0.7, 0.9, -0.5, 0.6))]  # frames may have their own intrinsics
    segments = []
    for _ in range(12):
        n = int(rng.integers(10, 300))
        segments.append(PlaneSamples(int(rng.integers(0, 2)), rng.uniform(1.0, 4.0, n),
                                     rng.uniform([-0.8, -0.6], [0.8, 0.6], (n, 2))))
    x = rng.normal(0.0, 0.02, (2, SIZE))  # warps of a few per cent: residuals on both sides of the threshold
    x[:, 1] = rng.uniform(-0.2, 0.2, 2)
    term = Planarity(segments, grids, sigma=0.005, samples_per_segment=30.0, shift_col=1, node_col=2)
    cost, hessian, gradient = _numpy_terms(segments, grids, x, 0.005, 1, 2)
    got_h, got_g = np.zeros_like(hessian), np.zeros_like(gradient)
    term.add_to(got_h, got_g, x)
    np.testing.assert_allclose(term.cost(x), cost, rtol=1e-12)
    np.testing.assert_allclose(got_h, hessian, rtol=1e-10, atol=1e-10 * np.abs(hessian).max())
    np.testing.assert_allclose(got_g, gradient, rtol=1e-10, atol=1e-10 * np.abs(gradient).max())
