"""Scaffold-GS's volume term: the mean product of the step's decoded neural Gaussians' scales
(metres^3; `city-super/Scaffold-GS` `train.py`, weight 0.01), which keeps them from growing into
large blurred blobs. It reads the decoded Gaussians the ``scaffold`` model leaves in the meta."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor

from lhgs.config import require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.model.scaffold import volume_regularizer
from lhgs.registry import register


@register("regularizer", "scaffold_volume")
@dataclass(frozen=True)
class ScaffoldVolume:
    models: ClassVar[tuple[str, ...]] = ("scaffold",)
    weight: float = 0.01

    def validate(self) -> None:
        require_non_negative(self, "weight")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        metas = ctx.render.meta.get("groups", [ctx.render.meta])
        return torch.stack([volume_regularizer(m["neural"]) for m in metas]).mean()
