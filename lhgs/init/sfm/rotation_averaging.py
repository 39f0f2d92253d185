"""Absolute rotations from pairwise relative rotations (R_j = R_ij R_i, OpenCV world-to-camera).

Initialisation chains relative rotations along the maximum spanning tree of the pair
graph (edge weight: number of inlier matches); a robust nonlinear refinement then uses
every pair. The root's rotation is fixed: it is the rotation gauge.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix, lil_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
from scipy.spatial.transform import Rotation

# Robust-loss scale: pairs whose rotation disagrees by more than ~1 degree with the
# consensus count linearly, not quadratically, so one bad pair cannot bend the chain.
_LOSS_SCALE_RAD = np.radians(1.0)

Pairs = dict[tuple[int, int], np.ndarray]  # (i, j) -> R_ij [3, 3]


def average_rotations(n: int, relative: Pairs, weights: dict[tuple[int, int], float], root: int,
                      root_rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations [n, 3, 3] and a mask [n] of the nodes connected to ``root`` (the others
    are left as identity and must not be used)."""
    rotations, reached = _chain(n, relative, weights, root, root_rotation)
    pairs = [p for p in relative if reached[p[0]] and reached[p[1]]]
    free = [k for k in range(n) if reached[k] and k != root]
    if not free:
        return rotations, reached
    column = {k: c for c, k in enumerate(free)}
    rel = Rotation.from_matrix(np.stack([relative[p] for p in pairs]))
    sqrt_w = np.sqrt(np.array([weights[p] for p in pairs]))[:, None]
    idx_i = np.array([p[0] for p in pairs])
    idx_j = np.array([p[1] for p in pairs])

    def residuals(x: np.ndarray) -> np.ndarray:
        all_rotvecs = Rotation.from_matrix(rotations).as_rotvec()
        all_rotvecs[free] = x.reshape(-1, 3)
        rots = Rotation.from_rotvec(all_rotvecs)
        return ((rel * rots[idx_i] * rots[idx_j].inv()).as_rotvec() * sqrt_w).ravel()

    sparsity = lil_matrix((3 * len(pairs), 3 * len(free)), dtype=np.int8)
    for r, (i, j) in enumerate(pairs):
        for k in (i, j):
            if k in column:
                sparsity[3 * r:3 * r + 3, 3 * column[k]:3 * column[k] + 3] = 1
    x0 = Rotation.from_matrix(rotations[free]).as_rotvec().ravel()
    fit = least_squares(residuals, x0, jac_sparsity=sparsity, loss="soft_l1", f_scale=_LOSS_SCALE_RAD, x_scale="jac")
    rotations[free] = Rotation.from_rotvec(fit.x.reshape(-1, 3)).as_matrix()
    return rotations, reached


def _chain(n: int, relative: Pairs, weights: dict[tuple[int, int], float], root: int,
           root_rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows = [p[0] for p in relative]
    cols = [p[1] for p in relative]
    # Negated weights: scipy's minimum spanning tree is then the maximum-weight tree.
    graph = coo_matrix((-np.array([weights[p] for p in relative], dtype=np.float64), (rows, cols)), shape=(n, n))
    tree = minimum_spanning_tree(graph)
    tree = tree + tree.T
    order, parent = breadth_first_order(tree, root, directed=False)
    rotations = np.tile(np.eye(3), (n, 1, 1))
    reached = np.zeros(n, dtype=bool)
    rotations[root] = root_rotation
    reached[root] = True
    for k in order[1:]:
        p = parent[k]
        R_pk = relative[(p, k)] if (p, k) in relative else relative[(k, p)].T
        rotations[k] = R_pk @ rotations[p]
        reached[k] = True
    return rotations, reached
