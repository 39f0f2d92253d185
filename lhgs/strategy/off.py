"""The ``off`` strategy: the initial Gaussians are kept as they are (no growth, no pruning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lhgs.registry import register
from lhgs.train.context import StepContext


@register("strategy", "off")
@dataclass(frozen=True)
class NoStrategy:
    # Every strategy says whether it reads the absolute 2D gradient (the renderer fills it only then).
    absgrad: bool = False

    def initialize_state(self, scene_scale: float) -> dict[str, Any]:
        return {}

    def step_pre_backward(self, ctx: StepContext) -> None:
        pass

    def step_post_backward(self, ctx: StepContext) -> None:
        pass
