"""The ``geometric`` strategy: ADC with GeoGaussian's geometry-consistent densification
(Li et al., ECCV 2024; docs/paper.md §7.3).

A clone of a planar Gaussian (``state["planar"]``, set from the init and kept in step by the
surgery) is placed in its parent's tangent plane instead of on the parent: offset by a draw of
the parent's two in-plane standard deviations along its two longer axes, none along the normal
(the shortest axis), so that densification thickens a wall's cover without leaving the wall.
Splits, pruning and the reset are ADC's; GeoGaussian's own thresholds (prune opacity 0.05,
densify until 10k of 30k) are the method file's.

GeoGaussian moves a planar clone by its accumulated 3D position gradient over its count; this
trainer accumulates the 2D gradients only, so the tangent-plane draw stands for that step
(docs/baselines.md: "simplified").
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.render.camera.covariance import quat_to_rotmat
from lhgs.strategy.adc import ADC


@register("strategy", "geometric")
@dataclass(frozen=True)
class Geometric(ADC):
    @torch.no_grad()
    def _place_clones(self, ctx: StepContext, clones: Tensor) -> None:
        planar = ctx.state.get("planar")
        if planar is None or len(clones) == 0:
            return
        idx = clones[planar[clones]]
        if len(idx) == 0:
            return
        model = ctx.model
        rot = quat_to_rotmat(model.quats[idx])  # [M, 3, 3] columns: the Gaussian's axes (world)
        scales = model.scales[idx]  # [M, 3] metres
        order = scales.argsort(dim=1, descending=True)[:, :2]  # the two in-plane axes
        axes = rot.gather(2, order[:, None, :].expand(-1, 3, -1))  # [M, 3, 2]
        sigma = scales.gather(1, order)  # [M, 2]
        draw = torch.randn(len(idx), 2, generator=ctx.generator) * sigma
        model.params["means"].data[idx] += torch.einsum("mik,mk->mi", axes, draw)
