"""The growing point set of the plane scaffold: world-space points with their plane normal,
colour, plane id and the frame that added them."""

from __future__ import annotations

import numpy as np

from lhgs.init.base import PointCloud
from lhgs.init.scaffold.lifting import FrameLift


class ScaffoldPoints:
    """Per-frame chunks for the cloud, and the float64 points and normals the overlap projection
    reads once per frame, in buffers that double when full (concatenating them anew copied the
    whole scaffold every frame)."""

    def __init__(self) -> None:
        self._chunks: list[dict[str, np.ndarray]] = []
        self._means: np.ndarray = np.zeros((0, 3))  # [capacity, 3]; rows past _count unused
        self._normals: np.ndarray = np.zeros((0, 3))
        self._count = 0
        self._next_plane = 0  # plane ids are unique per (frame, segment)

    def means(self) -> np.ndarray:
        """[N, 3] world points so far (metres)."""
        return self._means[: self._count]

    def normals(self) -> np.ndarray:
        """[N, 3] world plane normals so far, NaN rows for points on no plane."""
        return self._normals[: self._count]

    def add(self, lift: FrameLift, new: np.ndarray, rays: np.ndarray, viewmat: np.ndarray, colors: np.ndarray,
            frame: int) -> None:
        """Add a frame's newly observed pixels ``new`` [P] (bool) lifted to ``lift.depth``.

        rays [P, 3] camera rays (z = 1), viewmat [4, 4] OpenCV world-to-camera, colors [P, 3] sRGB.
        """
        idx = np.flatnonzero(new)
        rot_c2w = viewmat[:3, :3].T
        cam = rays[idx] * lift.depth[idx, None]
        world = (cam - viewmat[:3, 3]) @ rot_c2w.T
        normals = lift.normals[idx] @ rot_c2w.T  # NaN rows (no plane) stay NaN
        plane = lift.plane[idx]
        plane_ids = np.where(plane >= 0, plane + self._next_plane, -1)
        self._next_plane += lift.planes
        self._chunks.append(
            {
                "means": world.astype(np.float32),
                "colors": colors[idx].astype(np.float32),
                "normals": normals.astype(np.float32),
                "plane_ids": plane_ids.astype(np.int32),
                "frame_ids": np.full(len(idx), frame, dtype=np.int32),
            }
        )
        self._append(world, normals)

    def _append(self, world: np.ndarray, normals: np.ndarray) -> None:
        """Append rows [K, 3] to the points and normals, doubling the buffers when full."""
        end = self._count + len(world)
        if end > len(self._means):
            capacity = max(end, 2 * len(self._means))
            self._means = np.concatenate([self._means[: self._count], np.empty((capacity - self._count, 3))])
            self._normals = np.concatenate([self._normals[: self._count], np.empty((capacity - self._count, 3))])
        self._means[self._count : end] = world
        self._normals[self._count : end] = normals
        self._count = end

    def cloud(self) -> PointCloud:
        """All points added so far (at least one frame must have been added)."""
        return PointCloud(**{key: np.concatenate([c[key] for c in self._chunks]) for key in self._chunks[0]})
