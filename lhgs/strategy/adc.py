"""The ``adc`` strategy: 3DGS adaptive density control, as gsplat 1.5.3's ``DefaultStrategy``.

Every step before ``refine_stop``: accumulate, per Gaussian and per view where it is visible
(radii > 0 on both axes), the norm of its 2D-mean gradient scaled to NDC (x by width/2, y by
height/2, both by the number of rendered views), and count those views. On each refine step:
clone (mean gradient above the threshold, max scale <= ``grow_scale3d`` x scene scale), split
the larger ones, then prune (opacity < ``prune_opa``; and, after the first opacity reset, max
world scale > ``prune_scale3d`` x scene scale), then zero the statistics. On each reset step
(also before ``refine_stop``) clamp opacities to 2 x ``prune_opa``. Refine runs before the reset
when both fall on one step, as in gsplat.

Differences from gsplat:
- Milestones are on the paper's 30k clock, mapped with ``ctx.clock``.
- The reset fires: gsplat's ``step % reset_every == 0 & step > 0`` parses as
  ``step % reset_every == (0 & step) > 0`` and is never true.
- Two gradient thresholds: ``grow_grad2d`` on real captures, ``grow_grad2d_synthetic`` on
  synthetic ones (``SetupContext.synthetic``, kept as ``state["synthetic"]``).
- Cloned Gaussians inherit the parent's Adam moments (``lhgs.model.surgery``); gsplat and
  graphdeco start them at zero.

State (``initialize_state``, from the run's ``SetupContext``): ``scene_scale``; ``synthetic``;
``planar`` ([N] bool or None: the init's planar flags, kept in step by the surgery; what
GeoGaussian's densification and plane terms act on); ``grad2d`` and ``count`` ([N] tensors,
created on the first step); ``n_resets`` (reported through ``summary``); ``last_refine`` =
{"step", "cloned", "split", "pruned"} of the latest refine (None before the first). An empty
model after pruning is a defined outcome: nothing here fails on N = 0, and the trainer stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor

from lhgs.config import require_non_negative, require_positive
from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.model import surgery
from lhgs.registry import register

# Children per split and the scale divisor (3DGS, gsplat: fixed).
SPLIT_CHILDREN = 2
SPLIT_SHRINK = 1.6


@register("strategy", "adc")
@dataclass(frozen=True)
class ADC:
    # Reads per-Gaussian parameters: only explicit Gaussians (train.config checks the composition).
    models: ClassVar[tuple[str, ...]] = ("gaussians",)
    # Milestones on the paper's 30k clock (gsplat's DefaultStrategy defaults).
    # Refine only on steps strictly after this one.
    refine_start: int = 500
    # No statistics, refine or reset from this step on.
    refine_stop: int = 15_000
    refine_every: int = 100
    # Opacity reset interval; oversized pruning starts after the first reset.
    reset_every: int = 3000
    # Gaussians less opaque than this are pruned; the reset clamps opacities to twice it.
    prune_opa: float = 0.005
    # Threshold on the mean NDC gradient norm for growth (3DGS; LighthouseGS: 0.0008 real).
    grow_grad2d: float = 0.0002
    # The threshold on synthetic scenes; None = grow_grad2d (LighthouseGS: 0.0004).
    grow_grad2d_synthetic: float | None = None
    # Max scale, as a share of the scene scale, up to which a Gaussian is cloned, not split.
    grow_scale3d: float = 0.01
    # Max scale, as a share of the scene scale, beyond which a Gaussian is pruned.
    prune_scale3d: float = 0.1
    # Accumulate AbsGS's absolute gradient (the renderer must be called with absgrad=True).
    absgrad: bool = False
    # Split children keep the parent's combined opacity (gsplat's experimental option).
    revised_opacity: bool = False
    # Only Gaussians more opaque than this grow (DNGaussian's split_opacity_thresh 0.1; 3DGS: 0).
    grow_min_opacity: float = 0.0
    # Most Gaussians growth may reach (the highest mean gradients grow first); None: no cap, as
    # 3DGS. The cpu profile sets one: a 2-core CPU cannot step the millions 3DGS grows to.
    max_gaussians: int | None = None
    # A prune never leaves fewer Gaussians than this share of the initial count: it removes the
    # least opaque of its candidates down to the floor, and the run reports each time it did
    # (``prune_floor_hits``). 3DGS has none (0): a size rule measured against a wrong scene scale
    # once pruned all but 20 of 75k Gaussians. 0.1 is far below what a healthy run prunes to.
    prune_floor: float = 0.1

    def validate(self) -> None:
        require_positive(self, "refine_every", "reset_every", "prune_opa", "grow_grad2d", "grow_grad2d_synthetic",
                         "grow_scale3d", "prune_scale3d")
        require_non_negative(self, "refine_start", "grow_min_opacity", "prune_floor")
        if self.prune_floor > 1.0:
            raise ValueError(f"prune_floor = {self.prune_floor}: must be a share in [0, 1]")
        require_positive(self, "max_gaussians")
        if self.refine_stop < self.refine_start:
            raise ValueError(f"refine_stop = {self.refine_stop}: must be >= refine_start = {self.refine_start}")
        if self.prune_opa >= 0.5:
            raise ValueError(f"prune_opa = {self.prune_opa}: must be < 0.5 "
                             "(the reset value 2 x prune_opa is an opacity)")

    # Hooks ---------------------------------------------------------------------------------
    def initialize_state(self, setup: SetupContext) -> dict[str, Any]:
        return {"scene_scale": setup.scene_scale, "grad2d": None, "count": None, "n_resets": 0, "last_refine": None,
                "synthetic": setup.synthetic, "planar": setup.planar,
                "prune_floor_n": math.ceil(self.prune_floor * setup.n_gaussians), "prune_floor_hits": 0}

    def summary(self, state: dict[str, Any]) -> dict[str, Any]:
        return {"n_resets": state["n_resets"], "prune_floor_hits": state["prune_floor_hits"]}

    def step_pre_backward(self, ctx: StepContext) -> None:
        means2d = _meta(ctx)["means2d"]
        if not means2d.requires_grad:
            raise ValueError("strategy adc: render.meta['means2d'] does not require grad; render with trainable means")
        means2d.retain_grad()

    @torch.no_grad()
    def step_post_backward(self, ctx: StepContext) -> None:
        if ctx.step >= ctx.clock.at(self.refine_stop):
            return
        self._accumulate(ctx)
        if ctx.step > ctx.clock.at(self.refine_start) and ctx.clock.every(ctx.step, self.refine_every):
            self._refine(ctx)
        if ctx.clock.every(ctx.step, self.reset_every):
            self._reset(ctx)

    # Pieces (``stable`` reuses them) ---------------------------------------------------------
    def grad_threshold(self, state: dict[str, Any]) -> float:
        """The growth threshold for this run's kind of scene (``state["synthetic"]``)."""
        if state.get("synthetic", False) and self.grow_grad2d_synthetic is not None:
            return self.grow_grad2d_synthetic
        return self.grow_grad2d

    def _accumulate(self, ctx: StepContext) -> None:
        meta, state = _meta(ctx), ctx.state
        means2d = meta["means2d"]  # [C, N, 2] pixels
        grads = getattr(means2d, "absgrad", None) if self.absgrad else means2d.grad
        if self.absgrad and grads is None:
            raise ValueError("strategy adc: absgrad = true needs the renderer called with absgrad=True")
        visible = (meta["radii"] > 0).all(dim=-1)  # [C, N]
        if state["grad2d"] is None:
            n = means2d.shape[1]
            state["grad2d"] = torch.zeros(n, device=means2d.device)
            state["count"] = torch.zeros(n, device=means2d.device)
        if grads is not None:  # None: the loss did not reach any 2D mean
            n_cams = meta["n_cameras"]
            to_ndc = grads.new_tensor([meta["width"] / 2.0 * n_cams, meta["height"] / 2.0 * n_cams])
            norms = (grads * to_ndc).norm(dim=-1)  # [C, N]
            state["grad2d"] += torch.where(visible, norms, torch.zeros_like(norms)).sum(dim=0)
        state["count"] += visible.sum(dim=0).to(state["count"].dtype)

    def _refine(self, ctx: StepContext) -> None:
        cloned, split = self._grow(ctx)
        record = {"step": ctx.step, "cloned": cloned, "split": split, **self._prune(ctx)}
        ctx.state["grad2d"].zero_()
        ctx.state["count"].zero_()
        ctx.state["last_refine"] = record

    def _grow(self, ctx: StepContext) -> tuple[int, int]:
        """Clone the small and split the large Gaussians with a high mean gradient: (cloned, split)."""
        model, state = ctx.model, ctx.state
        mean_grad = state["grad2d"] / state["count"].clamp_min(1)  # [N]
        eligible = (mean_grad > self.grad_threshold(state)) & (model.opacities > self.grow_min_opacity)
        high = _within_budget(mean_grad, eligible, (self.max_gaussians or 2**62) - len(model))
        small = model.scales.max(dim=-1).values <= self.grow_scale3d * state["scene_scale"]
        clone, split = high & small, high & ~small
        n_clone, n_split = int(clone.sum()), int(split.sum())
        if n_clone:
            n_before = len(model)
            surgery.duplicate(model, clone, state)
            self._place_clones(ctx, torch.arange(n_before, len(model)))
            # The clones are appended after the originals and are not split.
            split = torch.cat([split, split.new_zeros(n_clone)])
        if n_split:
            surgery.split(model, split, state, ctx.generator, n_children=SPLIT_CHILDREN, shrink=SPLIT_SHRINK,
                          revised_opacity=self.revised_opacity)
        return n_clone, n_split

    def _place_clones(self, ctx: StepContext, clones: Tensor) -> None:
        """Move the fresh clones (indices [M]); 3DGS leaves a clone on its parent."""

    def _low_opacity_mask(self, ctx: StepContext) -> Tensor:
        """[N] bool: opacity below ``prune_opa``."""
        return ctx.model.opacities < self.prune_opa

    def _oversized_mask(self, ctx: StepContext) -> Tensor:
        """[N] bool: max world scale above ``prune_scale3d`` x scene scale, once past the first reset."""
        model = ctx.model
        if ctx.step <= ctx.clock.interval(self.reset_every):
            return torch.zeros(len(model), dtype=torch.bool, device=model.means.device)
        return model.scales.max(dim=-1).values > self.prune_scale3d * ctx.state["scene_scale"]

    def _prune_mask(self, ctx: StepContext) -> Tensor:
        """[N] bool: the Gaussians this refine removes."""
        return self._low_opacity_mask(ctx) | self._oversized_mask(ctx)

    def _prune(self, ctx: StepContext) -> dict[str, int]:
        return {"pruned": self._remove(ctx, self._prune_mask(ctx))}

    def _remove(self, ctx: StepContext, mask: Tensor) -> int:
        """Remove the Gaussians in ``mask`` [N] bool, down to the floor at most; the number removed."""
        mask = self._floored(ctx, mask)
        n = int(mask.sum())
        if n:
            surgery.remove(ctx.model, mask, ctx.state)
        return n

    def _floored(self, ctx: StepContext, mask: Tensor) -> Tensor:
        """``mask`` [N] bool, or the least opaque of its Gaussians that leave the floor standing."""
        room = max(len(ctx.model) - ctx.state["prune_floor_n"], 0)
        if int(mask.sum()) > room:
            ctx.state["prune_floor_hits"] += 1
        return _within_budget(-ctx.model.opacities, mask, room)

    def _reset(self, ctx: StepContext) -> None:
        surgery.reset_opacity(ctx.model, 2.0 * self.prune_opa)
        ctx.state["n_resets"] += 1


def _meta(ctx: StepContext) -> dict[str, Any]:
    if ctx.render is None:
        raise ValueError("strategy hooks need ctx.render (the step's render)")
    return ctx.render.meta


def _within_budget(score: Tensor, candidates: Tensor, room: int) -> Tensor:
    """``candidates`` [N] bool reduced to the ``room`` with the highest ``score`` [N] (each grows by one)."""
    if int(candidates.sum()) <= room:
        return candidates
    keep = torch.zeros_like(candidates)
    if room > 0:
        ranked = torch.where(candidates, score, torch.full_like(score, -torch.inf))
        keep[torch.topk(ranked, room).indices] = True
    return keep
