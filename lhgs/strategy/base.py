"""The interface of a ``strategy`` registry entry."""

from __future__ import annotations

from typing import Any, Protocol

from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext


class Strategy(Protocol):
    """A config dataclass with these methods; it holds hyperparameters only."""

    absgrad: bool  # whether the renderer must fill ``meta["means2d"].absgrad`` (AbsGS)

    def initialize_state(self, setup: SetupContext) -> dict[str, Any]:
        """The running state of one run (per-Gaussian statistics are tensors with first dim N,
        which ``lhgs.model.surgery`` keeps in step with the Gaussians)."""

    def summary(self, state: dict[str, Any]) -> dict[str, Any]:
        """What a run reports of the state (e.g. ``n_resets``), JSON-ready."""

    def step_pre_backward(self, ctx: StepContext) -> None:
        """Called after rendering, before backward (e.g. to retain the 2D means' gradient)."""

    def step_post_backward(self, ctx: StepContext) -> None:
        """Called after backward and the optimizer step; may change the Gaussians via surgery."""
