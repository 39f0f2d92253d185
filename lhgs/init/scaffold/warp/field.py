"""A smooth multiplicative depth warp over the image: a bilinear membrane of log factors on a
coarse grid of nodes, the model of a monocular prior's low-frequency error.

A depth prior is wrong by a smooth factor across the image (a few per cent, about a cycle per
image), which one scale and shift per frame cannot remove; chained over the overlaps of a sweep,
each frame's left-to-right tilt adds to the next frame's scale, and the per-frame scales drift
by several per cent around a room. The grid gives each frame a few nodes more (a log factor
each, bilinear between them) to absorb that tilt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WarpGrid:
    """A ``nodes_x`` x ``nodes_y`` grid spanning the image, in normalised camera coordinates."""

    nodes_x: int
    nodes_y: int
    extent: tuple[float, float, float, float]  # x0, x1, y0, y1 of the image's pixel centres

    @property
    def size(self) -> int:
        return self.nodes_x * self.nodes_y

    @staticmethod
    def of_image(K: np.ndarray, height: int, width: int, nodes_x: int, nodes_y: int) -> WarpGrid:
        """The grid over a pinhole image with intrinsics K [3, 3] (pixels)."""
        x0, x1 = (0.5 - K[0, 2]) / K[0, 0], (width - 0.5 - K[0, 2]) / K[0, 0]
        y0, y1 = (0.5 - K[1, 2]) / K[1, 1], (height - 0.5 - K[1, 2]) / K[1, 1]
        return WarpGrid(nodes_x, nodes_y, (x0, x1, y0, y1))

    def bilinear(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Node indices [N, 4] and bilinear weights [N, 4] of positions xy [N, 2] (clamped to the grid)."""
        x0, x1, y0, y1 = self.extent
        gx = np.clip((xy[:, 0] - x0) / (x1 - x0), 0.0, 1.0) * (self.nodes_x - 1)
        gy = np.clip((xy[:, 1] - y0) / (y1 - y0), 0.0, 1.0) * (self.nodes_y - 1)
        ix = np.minimum(gx.astype(np.int64), max(self.nodes_x - 2, 0))
        iy = np.minimum(gy.astype(np.int64), max(self.nodes_y - 2, 0))
        fx, fy = gx - ix, gy - iy
        ix1, iy1 = np.minimum(ix + 1, self.nodes_x - 1), np.minimum(iy + 1, self.nodes_y - 1)
        nx = self.nodes_x
        index = np.stack([iy * nx + ix, iy * nx + ix1, iy1 * nx + ix, iy1 * nx + ix1], 1)
        weight = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], 1)
        return index, weight

    def log_factor(self, nodes: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """[N] the warp's log depth factor at xy [N, 2] for node values [size]."""
        index, weight = self.bilinear(xy)
        return (weight * nodes[index]).sum(1)

    def differences(self) -> np.ndarray:
        """[E, size] first differences between horizontally and vertically neighbouring nodes."""
        rows = []
        for y in range(self.nodes_y):
            for x in range(self.nodes_x):
                k = y * self.nodes_x + x
                for other in (([k + 1] if x + 1 < self.nodes_x else [])
                              + ([k + self.nodes_x] if y + 1 < self.nodes_y else [])):
                    row = np.zeros(self.size)
                    row[k], row[other] = -1.0, 1.0
                    rows.append(row)
        return np.array(rows).reshape(-1, self.size)
