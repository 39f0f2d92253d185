"""GeoGaussian's normal-consistency term (PAPER_FACTS §7): the normals of a visible planar
Gaussian and of its k planar neighbours should agree.

    L_normal = mean_i mean_{j in N(i)} (1 - |n_i . n_j|)

with n the axis of the smallest scale (its sign is arbitrary, hence the absolute value), over
the neighbourhoods of ``coplanarity.visible_neighbourhoods``. Unit-free; 0 when parallel.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from lhgs.config import require_non_negative, require_positive
from lhgs.regularizer.base import Needs
from lhgs.regularizer.coplanarity import visible_neighbourhoods
from lhgs.regularizer.planar_neighbours import gaussian_normals
from lhgs.registry import register
from lhgs.train.context import StepContext


@register("regularizer", "normal_consistency")
@dataclass(frozen=True)
class NormalConsistency:
    # GeoGaussian's weight of its normal term.
    weight: float = 0.01
    # Neighbours per Gaussian and their normal gate, as the coplanarity term's (one table).
    k: int = 4
    max_normal_gap: float = 0.004

    def validate(self) -> None:
        require_non_negative(self, "weight")
        require_positive(self, "k", "max_normal_gap")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        centres, table = visible_neighbourhoods(ctx, self.k, self.max_normal_gap)
        if len(centres) == 0:
            return ctx.model.means.sum() * 0.0
        model = ctx.model
        own = gaussian_normals(model.quats[centres], model.scales[centres])  # [M, 3]
        others = gaussian_normals(model.quats[table.reshape(-1)], model.scales[table.reshape(-1)]).reshape(*table.shape, 3)
        return (1.0 - (own[:, None, :] * others).sum(-1).abs()).mean()
