"""The ``off`` strategy: the initial Gaussians are kept as they are (no growth, no pruning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.registry import register


@register("strategy", "off")
@dataclass(frozen=True)
class NoStrategy:
    # Every strategy says whether it reads the absolute 2D gradient (the renderer fills it only then).
    absgrad: bool = False

    def initialize_state(self, setup: SetupContext) -> dict[str, Any]:
        return {}

    def summary(self, state: dict[str, Any]) -> dict[str, Any]:
        return {"n_resets": 0}  # it never resets opacities

    def step_pre_backward(self, ctx: StepContext) -> None:
        pass

    def step_post_backward(self, ctx: StepContext) -> None:
        pass
