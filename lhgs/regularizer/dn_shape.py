"""DNGaussian's shape, scale and opacity regularizers (docs/paper.md §7.4), one weighted sum:

    shape   = mean_i max(s_i) / min(s_i)               (weight 1e-3)
    scale   = mean_i max(s_i)^2                        (metres^2, weight 1e-3)
    opacity = 1 - mean(o^2 | o > 0.2) + mean((1 - o)^2 | o < 0.2)    (weight 1e-2)

over every Gaussian (s its three scales, o its opacity); a mean over an empty set counts 0.
The opacity term pushes opacities towards 0 or 1 (DNGaussian's "binarization").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor

from lhgs.config import require_non_negative
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register

# The opacity that splits the binarization's two sides (DNGaussian).
OPACITY_SPLIT = 0.2


@register("regularizer", "dn_shape")
@dataclass(frozen=True)
class DNShape:
    # Reads per-Gaussian parameters: only explicit Gaussians (train.config checks the composition).
    models: ClassVar[tuple[str, ...]] = ("gaussians",)
    # The parameters it gives a gradient on every Gaussian, in view or not (visible-only Adam).
    rows_out_of_view: ClassVar[tuple[str, ...]] = ("scales", "opacities")
    # The sum's own weight: its parts carry DNGaussian's weights below.
    weight: float = 1.0
    shape_weight: float = 1e-3
    scale_weight: float = 1e-3
    opacity_weight: float = 1e-2

    def validate(self) -> None:
        require_non_negative(self, "weight", "shape_weight", "scale_weight", "opacity_weight")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        scales, opacity = ctx.model.scales, ctx.model.opacities  # [N, 3] metres, [N]
        if len(opacity) == 0:
            return scales.sum() * 0.0
        largest, smallest = scales.max(dim=1).values, scales.min(dim=1).values
        shape = (largest / smallest).mean()
        scale = (largest * largest).mean()
        high, low = opacity > OPACITY_SPLIT, opacity < OPACITY_SPLIT
        binar = 1.0 - _mean(opacity * opacity, high) + _mean((1.0 - opacity) ** 2, low)
        return self.shape_weight * shape + self.scale_weight * scale + self.opacity_weight * binar


def _mean(values: Tensor, mask: Tensor) -> Tensor:
    return torch.where(mask, values, torch.zeros_like(values)).sum() / mask.sum().clamp_min(1)
