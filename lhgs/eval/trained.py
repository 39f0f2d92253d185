"""What training leaves for evaluation."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from torch import nn

from lhgs.data.views import SceneData
from lhgs.model.base import Model
from lhgs.regularizer.photometric import Photometric
from lhgs.render.backend.config import RendererConfig


@dataclass
class Trained:
    model: Model  # a ``model`` registry entry's built model
    pose: nn.Module  # per-training-frame corrections (``lhgs.context.correction``)
    tone: nn.Module
    scene: SceneData
    backend: RendererConfig  # what the test views are rendered through, as in training
    # The training's photometric term; test-time refinement minimises it too (the same form).
    photometric: Photometric = field(default_factory=Photometric)
    scene_scale_m: float = 0.0  # the scene scale the run trained under (lhgs.data.scene_scale)
    train_s: float = 0.0  # wall-clock seconds of training, evaluation excluded
    init_s: float = 0.0  # seconds the init took, or the cache read on a hit
    init_cache_hit: bool = False
    compile_s: float = 0.0  # seconds compiling or loading the renderer's kernels, before the clock
    steps_done: int = 0
    stage_s: dict[str, float] = field(default_factory=dict)  # seconds per step stage, summed over the run
    strategy_state: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)  # the strategy's report of its state (n_resets, ...)
