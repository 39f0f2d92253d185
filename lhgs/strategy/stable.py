"""The ``stable`` strategy: ADC plus LighthouseGS's stable pruning (docs/paper.md §2).

Among the *oversized* pruning candidates that lie in the image-overlap region, those with
opacity > ``keep_opacity`` are kept; low-opacity pruning and all growth are ADC's. The paper
leaves two things open; the decisions taken here:

1. Overlap region. A Gaussian is in it when its centre projects inside the image, in front of
   the near plane (``near_m``), of at least ``overlap_views`` training views
   (``ctx.train_cameras``, their device poses). Only the centre is tested: the candidates are
   large by definition, and a footprint test would put nearly all of them in the overlap. It is
   computed at prune time, for the candidates only (oversized, not low-opacity, opaque enough).
2. Opacity reset. Just after a reset every opacity is at most 2 x ``prune_opa``, so no
   Gaussian could pass the keep test at the next prune. At each reset the opacities just before
   it are recorded (``state["pre_reset_opacity"]``, an [N] tensor, so surgery keeps it in step
   with clones, splits and removals; split children inherit the parent's value). The first
   prune after a reset judges the keep test by max(current opacity, recorded opacity); then the
   record is cleared (None). Two resets without a prune in between keep the larger record.

``state["last_refine"]["kept_stable"]`` counts the Gaussians this rule kept at the latest refine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lhgs.config import require_positive
from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.strategy.adc import ADC
from lhgs.strategy.overlap import views_containing

PRE_RESET = "pre_reset_opacity"


@register("strategy", "stable")
@dataclass(frozen=True)
class Stable(ADC):
    # The paper's only threshold: oversized candidates more opaque than this are kept.
    keep_opacity: float = 0.5
    # "Overlapping regions in the image domain": seen by at least two training views.
    overlap_views: int = 2
    # Near plane (metres) of the overlap test: the renderer's default near plane.
    near_m: float = 0.01

    def validate(self) -> None:
        super().validate()
        require_positive(self, "overlap_views", "near_m")
        if not 0.0 <= self.keep_opacity < 1.0:
            raise ValueError(f"keep_opacity = {self.keep_opacity}: must lie in [0, 1)")

    def initialize_state(self, setup: SetupContext) -> dict[str, Any]:
        return {**super().initialize_state(setup), PRE_RESET: None}

    def _prune(self, ctx: StepContext) -> dict[str, int]:
        low = self._low_opacity_mask(ctx)
        oversized = self._oversized_mask(ctx)
        kept = self._kept_mask(ctx, oversized & ~low)
        pruned = self._remove(ctx, low | (oversized & ~kept))
        ctx.state[PRE_RESET] = None
        return {"pruned": pruned, "kept_stable": int(kept.sum())}

    def _kept_mask(self, ctx: StepContext, candidates: Tensor) -> Tensor:
        """[N] bool: the ``candidates`` [N] that are opaque enough and inside the overlap region."""
        opacity = ctx.model.opacities
        recorded = ctx.state.get(PRE_RESET)
        if recorded is not None:
            opacity = torch.maximum(opacity, recorded)
        kept = candidates & (opacity > self.keep_opacity)
        idx = kept.nonzero().squeeze(1)
        if len(idx):
            seen = views_containing(ctx.model.means[idx], ctx.train_cameras, self.near_m)
            kept[idx] = seen >= self.overlap_views
        return kept

    def _reset(self, ctx: StepContext) -> None:
        opacity = ctx.model.opacities.detach().clone()  # [N]
        recorded = ctx.state.get(PRE_RESET)
        ctx.state[PRE_RESET] = opacity if recorded is None else torch.maximum(opacity, recorded)
        super()._reset(ctx)
