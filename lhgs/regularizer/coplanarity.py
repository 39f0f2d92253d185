"""GeoGaussian's coplanarity term (Li et al. ECCV 2024, docs/paper.md §7.3): each visible planar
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

from lhgs.model.gaussians import GaussianModel
from lhgs.registry import register
from lhgs.regularizer.planar_neighbours import NeighbourhoodTerm


@register("regularizer", "coplanarity")
@dataclass(frozen=True)
class Coplanarity(NeighbourhoodTerm):
    # GeoGaussian's weight of its plane-offset term.
    weight: float = 0.05

    def of(self, model: GaussianModel, centres: Tensor, table: Tensor, normals: Tensor) -> Tensor:
        normal = normals[centres]  # [M, 3]
        group = torch.cat([model.means[centres][:, None], model.means[table]], dim=1)  # [M, k + 1, 3]
        offsets = (group * normal[:, None, :]).sum(-1)  # [M, k + 1] metres
        return offsets.var(dim=1, unbiased=False).mean()
