"""The plane flatness term: zero on an exact plane under any scale, positive once a warp bends it,
and a Gauss-Newton gradient that matches the cost's finite differences."""

from __future__ import annotations

import numpy as np

from lhgs.init.warp_field import WarpGrid
from lhgs.init.warp_planarity import Planarity, PlaneSamples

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
