"""What every initialization returns, and the interface its config implements."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from lhgs.data.capture import Capture


@dataclass
class PointCloud:
    """An initial point set in world coordinates (metres)."""

    means: np.ndarray  # [N, 3] float32
    colors: np.ndarray  # [N, 3] float32 sRGB in [0, 1]
    normals: np.ndarray | None = None  # [N, 3] unit world-space plane normals; NaN rows: no plane
    plane_ids: np.ndarray | None = None  # [N] int32, -1 where a point lies on no plane
    frame_ids: np.ndarray | None = None  # [N] int32, the frame that added the point

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def subset(self, index: np.ndarray) -> PointCloud:
        """The points selected by ``index`` (integer indices [M] or a mask [N]), every field alike."""

        def pick(arr: np.ndarray | None) -> np.ndarray | None:
            return None if arr is None else arr[index]

        return PointCloud(self.means[index], self.colors[index], pick(self.normals), pick(self.plane_ids),
                          pick(self.frame_ids))


@dataclass
class InitResult:
    points: PointCloud
    # [F, 4, 4] OpenCV world-to-camera poses for every frame when the init estimates its
    # own poses (spherical SfM); None keeps the capture's device poses.
    viewmats: np.ndarray | None = None
    stats: dict[str, Any] = field(default_factory=dict)  # counts, fallbacks, timings, warnings


class Initializer(Protocol):
    """An ``init`` registry entry: a config dataclass whose ``run`` builds the points."""

    def run(self, capture: Capture) -> InitResult: ...
