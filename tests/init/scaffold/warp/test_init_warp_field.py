"""The warp grid: bilinear weights, node interpolation and the smoothness differences."""

from __future__ import annotations

import numpy as np

from lhgs.init.scaffold.warp.field import WarpGrid


def _grid() -> WarpGrid:
    K = np.array([[100.0, 0.0, 80.0], [0.0, 100.0, 60.0], [0.0, 0.0, 1.0]])
    return WarpGrid.of_image(K, 120, 160, 4, 3)


def test_weights_are_a_partition_of_unity_and_hit_the_nodes():
    grid = _grid()
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = grid.extent
    xy = np.column_stack([rng.uniform(x0 - 0.1, x1 + 0.1, 500), rng.uniform(y0 - 0.1, y1 + 0.1, 500)])
    index, weight = grid.bilinear(xy)
    np.testing.assert_allclose(weight.sum(1), 1.0)
    assert weight.min() >= 0.0 and index.min() >= 0 and index.max() < grid.size
    nodes = rng.normal(size=grid.size)
    node_xy = np.array([[x0 + (x1 - x0) * i / 3, y0 + (y1 - y0) * j / 2] for j in range(3) for i in range(4)])
    np.testing.assert_allclose(grid.log_factor(nodes, node_xy), nodes, atol=1e-12)


def test_a_field_linear_in_the_image_is_reproduced_exactly():
    grid = _grid()
    x0, x1, y0, y1 = grid.extent
    plane = lambda xy: 0.01 + 0.02 * xy[:, 0] - 0.03 * xy[:, 1]  # noqa: E731
    node_xy = np.array([[x0 + (x1 - x0) * i / 3, y0 + (y1 - y0) * j / 2] for j in range(3) for i in range(4)])
    xy = np.random.default_rng(1).uniform([x0, y0], [x1, y1], size=(300, 2))
    np.testing.assert_allclose(grid.log_factor(plane(node_xy), xy), plane(xy), atol=1e-12)


def test_differences_join_each_node_to_its_right_and_lower_neighbour():
    diff = _grid().differences()
    assert diff.shape == (3 * 3 + 4 * 2, 12)
    np.testing.assert_array_equal(diff.sum(1), 0.0)
    assert np.all(np.abs(diff @ np.ones(12)) == 0.0) and np.linalg.matrix_rank(diff) == 11
