"""The interface of a ``regularizer`` registry entry: one weighted loss term.

The training loss is the sum of ``weight * term.loss(ctx)`` over the method's regularizer
table (the photometric term included). Each entry declares what it reads through ``needs``,
so the trainer renders depth or normals, and loads priors, only when some term uses them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from torch import Tensor

from lhgs.train.context import StepContext


@dataclass(frozen=True)
class Needs:
    """What a term reads from the step context."""

    depth: bool = False  # ctx.render.depth
    normals: bool = False  # ctx.render.normals
    prior_depth: bool = False  # ctx.priors.depth
    prior_normal: bool = False  # ctx.priors.normal

    def __or__(self, other: Needs) -> Needs:
        return Needs(*(a or b for a, b in zip(
            (self.depth, self.normals, self.prior_depth, self.prior_normal),
            (other.depth, other.normals, other.prior_depth, other.prior_normal),
        )))


class Regularizer(Protocol):
    weight: float  # multiplies the term in the total loss

    def needs(self) -> Needs: ...

    def loss(self, ctx: StepContext) -> Tensor:
        """The unweighted term, a scalar tensor."""
