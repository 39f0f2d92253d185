"""Random initialization (3DGS's fallback without SfM points): points uniform in a box around
the device cameras, with random colours."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lhgs.config import require_positive
from lhgs.data.capture import Capture
from lhgs.geometry.convention import invert_rigid
from lhgs.init.base import InitResult, PointCloud
from lhgs.registry import register


@register("init", "random")
@dataclass(frozen=True)
class RandomBox:
    # 3DGS's random init draws 100k points; the same count keeps the comparison with the
    # plane scaffold (100k after downsampling) at equal size.
    num_points: int = 100_000
    # The box reaches this far beyond the cameras' bounding box, in metres. None: the given
    # percentile of every training frame's depth prior, read as metres. The prior's scale is
    # unknown; a metric-depth prior (Depth Anything V2 metric) is within tens of percent of
    # metres, and random points only need a box that contains the room.
    margin_m: float | None = None
    # A high percentile rather than the maximum, so that a few far outliers of the prior (a
    # window, a doorway) do not inflate the box.
    depth_percentile: float = 98.0
    # Margin when there is no depth prior: a typical room's half-diagonal.
    default_margin_m: float = 3.0
    seed: int = 0

    def validate(self) -> None:
        if self.num_points < 1:
            raise ValueError(f"num_points = {self.num_points}: must be >= 1")
        require_positive(self, "margin_m")
        if not 0.0 < self.depth_percentile <= 100.0:
            raise ValueError(f"depth_percentile = {self.depth_percentile}: must lie in (0, 100]")

    def run(self, capture: Capture) -> InitResult:
        start = time.perf_counter()
        low, high, margin = self.box(capture)
        rng = np.random.default_rng(self.seed)
        means = rng.uniform(low, high, size=(self.num_points, 3)).astype(np.float32)
        colors = rng.uniform(0.0, 1.0, size=(self.num_points, 3)).astype(np.float32)
        stats = {"points": self.num_points, "box_min_m": low.tolist(), "box_max_m": high.tolist(), "margin_m": margin,
                 "time_s": time.perf_counter() - start}
        return InitResult(PointCloud(means, colors), None, stats)

    def box(self, capture: Capture) -> tuple[np.ndarray, np.ndarray, float]:
        """Lower and upper corner [3] of the box (world, metres) and the margin used."""
        indices = capture.train_indices or list(range(len(capture)))
        centres = invert_rigid(capture.viewmats(indices))[:, :3, 3]
        margin = self.margin_m if self.margin_m is not None else self._prior_margin(capture, indices)
        return centres.min(0) - margin, centres.max(0) + margin, margin

    def _prior_margin(self, capture: Capture, indices: list[int]) -> float:
        if not capture.has("prior_depth_file_path"):
            return self.default_margin_m
        depths = np.concatenate([capture.prior_depth_as_depth(i).ravel() for i in indices])
        depths = depths[depths > 0]
        return float(np.percentile(depths, self.depth_percentile)) if depths.size else self.default_margin_m
