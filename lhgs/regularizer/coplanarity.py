"""GeoGaussian's coplanarity term (Li et al. ECCV 2024, PAPER_FACTS §7): each visible planar
Gaussian and its k planar neighbours should lie in one plane, its own.

    L_coplanar = mean_i var_{j in {i} + N(i)} (n_i . x_j)

the variance of the plane offsets of the neighbourhood along the centre's normal n_i (the axis
of its smallest scale), over the planar Gaussians visible in the rendered view (radii > 0) with
k neighbours whose normals agree (``planar_neighbours``). In metres squared; 0 on a plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lhgs.config import require_non_negative, require_positive
from lhgs.regularizer.base import Needs
from lhgs.regularizer.planar_neighbours import gaussian_normals, planar_neighbours
from lhgs.registry import register
from lhgs.train.context import StepContext


@register("regularizer", "coplanarity")
@dataclass(frozen=True)
class Coplanarity:
    # GeoGaussian's weight of its plane-offset term.
    weight: float = 0.05
    # Neighbours per Gaussian (GeoGaussian: 4).
    k: int = 4
    # Neighbours count only if |n_i . n_j| > 1 - this (GeoGaussian: 0.004, about 5 degrees).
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
        normal = gaussian_normals(model.quats[centres], model.scales[centres])  # [M, 3]
        group = torch.cat([model.means[centres][:, None], model.means[table]], dim=1)  # [M, k + 1, 3]
        offsets = (group * normal[:, None, :]).sum(-1)  # [M, k + 1] metres
        return offsets.var(dim=1, unbiased=False).mean()


def visible_neighbourhoods(ctx: StepContext, k: int, max_normal_gap: float) -> tuple[Tensor, Tensor]:
    """The planar neighbourhoods (centres [M], neighbours [M, k]) whose centre the rendered views see."""
    centres, table = planar_neighbours(ctx, k, max_normal_gap)
    if len(centres) == 0:
        return centres, table
    visible = (ctx.render.meta["radii"] > 0).all(dim=-1).any(dim=0)  # [N]
    keep = visible[centres]
    return centres[keep], table[keep]
