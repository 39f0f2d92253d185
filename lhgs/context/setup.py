"""What a run's modules are set up from, once, before the first step."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor


@dataclass(frozen=True)
class SetupContext:
    # The scene's size in metres: the unit of the means' learning rate and of the strategies'
    # size thresholds (clone or split, prune as oversized).
    scene_scale: float
    # Whether the capture has ground-truth poses on every frame: rendered scenes do, real phone
    # captures do not (the paper's densification threshold differs between the two).
    synthetic: bool = False
    # [N] bool: which initial Gaussians start flat on a plane (GeoGaussian's planar points), or
    # None where the init does not say.
    planar: Tensor | None = None
    n_train_views: int = 0
    n_gaussians: int = 0  # the model's count at the start (the strategies' prune floor is a share of it)
