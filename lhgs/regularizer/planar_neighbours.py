"""The planar neighbourhoods of GeoGaussian's plane terms: for each planar Gaussian its k nearest
planar Gaussians (k = 4) whose normals agree with its own (cos > 1 - ``max_normal_gap``), and
every Gaussian's normal, the world axis of its smallest scale.

The neighbour table is recomputed when the set of Gaussians changes and every 3000 paper steps
(GeoGaussian recomputes its KNN after each densification and every 3000 iterations after
densification ends): it is cached in the step state under a key whose value is not a
per-Gaussian tensor, so the surgery leaves it alone, with the Gaussian count, the step of the
latest refine and the 3000-step period it was built for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from lhgs.config import require_non_negative, require_positive
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.model.gaussians import GaussianModel
from lhgs.render.camera.covariance import quat_to_rotmat
from lhgs.render.colour.normals import smallest_axis

CACHE = "planar_neighbours"
STEP_NORMALS = "step_normals"
# Paper steps between rebuilds while the set of Gaussians stays the same (GeoGaussian's 3000).
REFRESH_PAPER_STEPS = 3000


def gaussian_normals(quats: Tensor, scales: Tensor) -> Tensor:
    """[N, 3] unit world axes of the smallest scale of Gaussians (quats [N, 4], scales [N, 3])."""
    return smallest_axis(quat_to_rotmat(quats), scales)


def planar_neighbours(ctx: StepContext, k: int, max_normal_gap: float) -> tuple[Tensor, Tensor]:
    """(centres [M], neighbours [M, k]) indices of the planar Gaussians with k agreeing planar
    neighbours; both empty when there are none (a scene without planes, or too few)."""
    model, state = ctx.model, ctx.state
    refine = (state.get("last_refine") or {}).get("step")
    key = (len(model), refine, int(ctx.clock.paper(ctx.step) // REFRESH_PAPER_STEPS), k, max_normal_gap)
    cached = state.get(CACHE)
    if cached is not None and cached[0] == key:
        return cached[1], cached[2]
    centres, table = _build(model.means.detach(), gaussian_normals(model.quats.detach(), model.scales.detach()),
                            state.get("planar"), k, max_normal_gap)
    state[CACHE] = (key, centres, table)
    return centres, table


def _build(means: Tensor, normals: Tensor, planar: Tensor | None, k: int,
           max_normal_gap: float) -> tuple[Tensor, Tensor]:
    empty = torch.zeros(0, dtype=torch.long), torch.zeros((0, k), dtype=torch.long)
    if planar is None or int(planar.sum()) <= k:
        return empty
    idx = planar.nonzero().squeeze(1)
    points = means[idx].numpy().astype(np.float64)
    _, nn = cKDTree(points).query(points, k=k + 1)  # the first is the point itself
    nn = torch.as_tensor(nn[:, 1:], dtype=torch.long)  # [M, k] positions in idx
    n = normals[idx]
    agree = (n[:, None, :] * n[nn]).sum(-1).abs() > 1.0 - max_normal_gap  # normals' sign is arbitrary
    keep = agree.all(dim=1)
    return idx[keep], idx[nn[keep]]


def visible_neighbourhoods(ctx: StepContext, k: int, max_normal_gap: float) -> tuple[Tensor, Tensor]:
    """The planar neighbourhoods (centres [M], neighbours [M, k]) whose centre the rendered views see."""
    centres, table = planar_neighbours(ctx, k, max_normal_gap)
    if len(centres) == 0:
        return centres, table
    visible = (ctx.render.meta["radii"] > 0).all(dim=-1).any(dim=0)  # [N]
    keep = visible[centres]
    return centres[keep], table[keep]


@dataclass(frozen=True)
class NeighbourhoodTerm:
    """A loss over the visible planar neighbourhoods; a subclass gives ``of`` and its weight."""

    # Reads per-Gaussian parameters: only explicit Gaussians (train.config checks the composition).
    models: ClassVar[tuple[str, ...]] = ("gaussians",)
    # The parameters it gives a gradient on Gaussians in view or not (visible-only Adam).
    rows_out_of_view: ClassVar[tuple[str, ...]] = ("means", "quats", "scales")
    weight: float = 0.0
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
        return self.of(ctx.model, centres, table, step_normals(ctx))

    def of(self, model: GaussianModel, centres: Tensor, table: Tensor, normals: Tensor) -> Tensor:
        """The term over neighbourhoods centres [M] with neighbours table [M, k] (indices into the
        model), given every Gaussian's normal [N, 3] (with its graph)."""
        raise NotImplementedError


def step_normals(ctx: StepContext) -> Tensor:
    """[N, 3] every Gaussian's normal at this step, computed once for the terms that share it (kept
    in the state as a (step, tensor) pair, which the surgery does not touch)."""
    cached = ctx.state.get(STEP_NORMALS)
    if cached is None or cached[0] != ctx.step:
        cached = (ctx.step, gaussian_normals(ctx.model.quats, ctx.model.scales))
        ctx.state[STEP_NORMALS] = cached
    return cached[1]
