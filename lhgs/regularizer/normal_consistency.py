"""GeoGaussian's normal-consistency term (docs/paper.md §7.3): the normals of a visible planar
Gaussian and of its k planar neighbours should agree.

    L_normal = mean_i mean_{j in N(i)} (1 - |n_i . n_j|)

with n the axis of the smallest scale (its sign is arbitrary, hence the absolute value), over
the neighbourhoods of ``planar_neighbours.visible_neighbourhoods``. Unit-free; 0 when parallel.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from lhgs.model.gaussians import GaussianModel
from lhgs.registry import register
from lhgs.regularizer.planar_neighbours import NeighbourhoodTerm


@register("regularizer", "normal_consistency")
@dataclass(frozen=True)
class NormalConsistency(NeighbourhoodTerm):
    # GeoGaussian's weight of its normal term.
    weight: float = 0.01

    def of(self, model: GaussianModel, centres: Tensor, table: Tensor, normals: Tensor) -> Tensor:
        own, others = normals[centres], normals[table]  # [M, 3], [M, k, 3]
        return (1.0 - (own[:, None, :] * others).sum(-1).abs()).mean()
