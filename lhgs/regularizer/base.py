"""The interface of a ``regularizer`` registry entry: one weighted loss term.

The training loss is the sum of ``weight * term.loss(ctx)`` over the method's regularizer
table (the photometric term included). Each entry declares what it reads through ``needs``
(``lhgs.context.render.Needs``), so the trainer renders depth or normals, and loads priors,
only when some term uses them.
"""

from __future__ import annotations

from typing import Protocol

from torch import Tensor

from lhgs.context.render import Needs
from lhgs.context.step import StepContext


class Regularizer(Protocol):
    weight: float  # multiplies the term in the total loss

    def needs(self) -> Needs: ...

    def loss(self, ctx: StepContext) -> Tensor:
        """The unweighted term, a scalar tensor."""
