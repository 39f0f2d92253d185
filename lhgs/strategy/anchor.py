"""The ``anchor`` strategy: Scaffold-GS's anchor growing and pruning (`city-super/Scaffold-GS`
`scene/gaussian_model.py`: training_statis, adjust_anchor, anchor_growing; `train.py`;
`arguments/__init__.py`), for the ``scaffold`` model.

Statistics, every step strictly after ``start_stat`` and before ``update_until``: per anchor, the
summed opacity of its decoded Gaussians and the number of views in which it was visible; per
neural Gaussian (anchor, offset), the summed norm of its 2D-mean gradient in NDC (as ``adc``)
and the number of views in which it was rendered (radii > 0).

Every ``update_interval`` after ``update_from``:
- grow, on three levels i = 0, 1, 2: the neural Gaussians with a mean gradient of at least
  ``grad_threshold`` x 2^i, seen in more than half of ``success_threshold`` x the interval's
  steps, each kept with probability 1 - 0.5^(i+1), propose new anchors at their positions
  rounded to a grid of edge voxel x 16 / 4^i; a proposed cell that already holds an anchor is
  dropped; a new anchor starts with the largest feature among its proposers, zero offsets and
  the cell edge as its scales; then the counted Gaussians' statistics restart;
- prune the anchors seen in more than ``success_threshold`` x the interval's steps whose mean
  summed opacity per view is below ``min_opacity``; those anchors' statistics restart.

Difference: ``max_gaussians`` caps anchors x k (the highest-gradient proposals grow first), as the
cpu profile caps every method. Milestones are on the paper's 30k clock (``ctx.clock``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor

from lhgs.config import require_positive
from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.model import surgery
from lhgs.registry import register

# Proposal levels and their grid factors (Scaffold-GS: update_depth 3, update_init_factor 16,
# update_hierachy_factor 4).
LEVELS = 3
INIT_FACTOR = 16
HIERARCHY_FACTOR = 4


@register("strategy", "anchor")
@dataclass(frozen=True)
class AnchorStrategy:
    models: ClassVar[tuple[str, ...]] = ("scaffold",)
    # Paper-clock milestones (Scaffold-GS: start_stat 500, update_from 1500, update_interval 100,
    # update_until 15000).
    start_stat: int = 500
    update_from: int = 1500
    update_interval: int = 100
    update_until: int = 15_000
    # Mean NDC gradient norm from which a neural Gaussian proposes an anchor (level 0).
    grad_threshold: float = 0.0002
    # Anchors whose mean summed opacity per view falls below this are pruned.
    min_opacity: float = 0.005
    # Share of the interval's views a Gaussian (x 0.5) or an anchor must be seen in to count.
    success_threshold: float = 0.8
    # Most neural Gaussians (anchors x k) growth may reach; None: no cap, as Scaffold-GS.
    max_gaussians: int | None = None
    # The protocol's flag: growth reads the plain 2D gradient.
    absgrad: bool = False

    def validate(self) -> None:
        require_positive(self, "update_interval", "grad_threshold", "min_opacity", "success_threshold", "max_gaussians")
        if self.update_until < self.update_from:
            raise ValueError(f"update_until = {self.update_until}: must be >= update_from = {self.update_from}")
        if self.absgrad:
            raise ValueError("absgrad = true: Scaffold-GS grows anchors from the plain 2D gradient")

    def initialize_state(self, setup: SetupContext) -> dict[str, Any]:
        return {"opacity_accum": None, "anchor_views": None, "grad_accum": None, "grad_views": None,
                "last_refine": None}

    def summary(self, state: dict[str, Any]) -> dict[str, Any]:
        return {"n_resets": 0}  # it never resets opacities

    def step_pre_backward(self, ctx: StepContext) -> None:
        means2d = ctx.render.meta["means2d"]
        if means2d.requires_grad:  # nothing decoded: no gradient to keep
            means2d.retain_grad()

    @torch.no_grad()
    def step_post_backward(self, ctx: StepContext) -> None:
        clock = ctx.clock
        if not clock.at(self.start_stat) < ctx.step < clock.at(self.update_until):
            return
        self._accumulate(ctx)
        if ctx.step > clock.at(self.update_from) and clock.every(ctx.step, self.update_interval):
            grown = self._grow(ctx)
            ctx.state["last_refine"] = {"step": ctx.step, "grown": grown, "pruned": self._prune(ctx)}

    def _accumulate(self, ctx: StepContext) -> None:
        model, state, meta = ctx.model, ctx.state, ctx.render.meta
        A, k = model.n_anchors, model.cfg.n_offsets
        if state["opacity_accum"] is None:
            state.update(opacity_accum=torch.zeros(A), anchor_views=torch.zeros(A),
                         grad_accum=torch.zeros(A, k), grad_views=torch.zeros(A, k))
        g = meta["neural"]
        state["opacity_accum"].index_add_(0, g.anchor, g.opacities.detach())
        state["anchor_views"] += meta["visible_anchors"].float()
        grads = meta["means2d"].grad
        if grads is None:
            return
        seen = (meta["radii"][0] > 0).all(dim=-1)  # [M]
        to_ndc = grads.new_tensor([meta["width"] / 2.0, meta["height"] / 2.0])
        norms = (grads[0] * to_ndc).norm(dim=-1)[seen]
        flat = g.anchor[seen] * k + g.offset[seen]
        state["grad_accum"].view(-1).index_add_(0, flat, norms)
        state["grad_views"].view(-1).index_add_(0, flat, torch.ones_like(norms))

    def _counted(self, ctx: StepContext, share: float) -> float:
        return ctx.clock.interval(self.update_interval) * self.success_threshold * share

    def _grow(self, ctx: StepContext) -> int:
        model, state = ctx.model, ctx.state
        k = model.cfg.n_offsets
        views = state["grad_views"]
        mean_grad = state["grad_accum"] / views.clamp_min(1)  # [A0, k]
        counted = views > self._counted(ctx, 0.5)
        room = None if self.max_gaussians is None else self.max_gaussians // k - model.n_anchors
        n_before = model.n_anchors
        for level in range(LEVELS):
            if room is not None and room <= 0:
                break
            draw = torch.rand(counted.shape, generator=ctx.generator)
            candidates = (mean_grad >= self.grad_threshold * 2**level) & counted & (draw > 0.5 ** (level + 1))
            edge = model.voxel_size_m * (INIT_FACTOR // HIERARCHY_FACTOR**level)
            new = _proposals(model, candidates, mean_grad, edge, room)
            if new is not None:
                surgery.append(model, new, state)
                room = None if room is None else room - len(new["anchors"])
            # Later levels see the grown anchors (their candidates are all false).
            pad = model.n_anchors - len(candidates)
            mean_grad, counted = (torch.cat([t, t.new_zeros(pad, k)]) for t in (mean_grad, counted))
        state["grad_accum"][:n_before][counted[:n_before]] = 0
        state["grad_views"][:n_before][counted[:n_before]] = 0
        return model.n_anchors - n_before

    def _prune(self, ctx: StepContext) -> int:
        state = ctx.state
        counted = state["anchor_views"] > self._counted(ctx, 1.0)
        prune = counted & (state["opacity_accum"] < self.min_opacity * state["anchor_views"])
        state["opacity_accum"][counted] = 0
        state["anchor_views"][counted] = 0
        n = int(prune.sum())
        if n:
            surgery.remove(ctx.model, prune, state)
        return n


def _proposals(model, candidates: Tensor, mean_grad: Tensor, edge: float, room: int | None) -> dict[str, Tensor] | None:
    """New anchor rows from the candidate Gaussians [A, k] bool: one per grid cell of ``edge``
    (metres) that holds a candidate and no anchor yet, at most ``room`` (highest gradient first)."""
    if not bool(candidates.any()):
        return None
    cells = torch.round(model.positions().detach()[candidates] / edge).long()  # [P, 3]
    unique, inverse = torch.unique(cells, dim=0, return_inverse=True)
    occupied = torch.round(model.anchors / edge).long()
    taken = _member(unique, occupied)
    feats = model.features.detach()[:, None].expand(-1, candidates.shape[1], -1)[candidates]  # [P, F]
    best = torch.full((len(unique), feats.shape[1]), -torch.inf).scatter_reduce(
        0, inverse[:, None].expand_as(feats), feats, "amax")
    score = torch.full((len(unique),), -torch.inf).scatter_reduce(0, inverse, mean_grad[candidates], "amax")
    keep = (~taken).nonzero().squeeze(1)
    if room is not None and len(keep) > room:
        keep = keep[score[keep].argsort(descending=True)[:room]]
    if len(keep) == 0:
        return None
    m, k = len(keep), model.cfg.n_offsets
    return {
        "anchors": unique[keep].float() * edge,
        "offsets": torch.zeros(m, k, 3),
        "features": best[keep],
        "log_scaling": torch.full((m, 6), float(torch.log(torch.tensor(edge)))),
    }


def _member(rows: Tensor, table: Tensor) -> Tensor:
    """[R] bool: whether each integer row [R, 3] occurs in ``table`` [T, 3]."""
    both = torch.cat([table, rows])
    _, inverse, counts = torch.unique(both, dim=0, return_inverse=True, return_counts=True)
    in_table = torch.zeros(len(counts), dtype=torch.bool)
    in_table[inverse[: len(table)]] = True
    return in_table[inverse[len(table):]]
