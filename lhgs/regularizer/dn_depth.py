"""DNGaussian's depth passes (Li et al., CVPR 2024; docs/paper.md §7.4): the step's views rendered
again for depth, against the capture's monocular depth prior, by global-local normalization
(``depth_patches``).

- ``dn_hard_depth``: opacity fixed at 0.95, colour 1, scales and rotations detached: only the
  **means** learn, from step ``start`` (DNGaussian: every step).
- ``dn_soft_depth``: means, scales and rotations detached: only the **opacities** learn, from
  step ``start`` (DNGaussian: 1000 of 30k).

Each pass: 0.1 x local + 1.0 x global margin L2 over patches of a random size in [5, 17] pixels
(DNGaussian's LLFF range, drawn each step from the trainer's generator), plus 0.1 x the prior-
guided edge-aware depth smoothness from ``smooth_start`` (3000). The rendered depth is the
expected z-depth; the prior is the capture's in the depth space
(``Capture.prior_depth_as_depth``; DNGaussian's 255 - DPT disparity is depth-ordered the same
way). DNGaussian steps its optimiser after each pass; here the passes' losses join the step's
one loss, whose graph reaches only the tensors each pass leaves free, so each pass's gradients
are its own, summed into one Adam step (docs/baselines.md: "simplified").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor

from lhgs.config import require_non_negative, require_positive
from lhgs.context.render import Needs
from lhgs.context.step import StepContext
from lhgs.registry import register
from lhgs.regularizer.depth_patches import edge_aware_smoothness, margin_l2, normalized_patches

# The hard pass's fixed opacity (DNGaussian's render_for_depth).
HARD_OPACITY = 0.95


@dataclass(frozen=True)
class DepthPass:
    # Reads per-Gaussian parameters: only explicit Gaussians (train.config checks the composition).
    models: ClassVar[tuple[str, ...]] = ("gaussians",)
    # What the pass trains: "means" (hard) or "opacities" (soft); set by the two entries.
    TRAINS: ClassVar[str]
    # Multiplies the whole pass (DNGaussian: 1; the local, global and smoothness weights below).
    weight: float = 1.0
    # First step of the pass, on the paper's 30k clock (DNGaussian: hard 0, soft 1000).
    start: int = 0
    # Weights of the local and global normalized terms and of the smoothness.
    local_weight: float = 0.1
    global_weight: float = 1.0
    smooth_weight: float = 0.1
    # The smoothness joins from this paper step (DNGaussian: 3000).
    smooth_start: int = 3000
    # Patch edge in pixels, drawn uniformly in [min, max] each step (DNGaussian's LLFF: 5-17).
    patch_min: int = 5
    patch_max: int = 17
    # Normalized errors below this are ignored (DNGaussian's default error_tolerance).
    error_tolerance: float = 0.2

    def validate(self) -> None:
        require_non_negative(self, "weight", "start", "local_weight", "global_weight", "smooth_weight", "smooth_start",
                             "error_tolerance")
        require_positive(self, "patch_min")
        if self.patch_max < self.patch_min:
            raise ValueError(f"patch_max = {self.patch_max}: must be >= patch_min = {self.patch_min}")

    def needs(self) -> Needs:
        return Needs(prior_depth=True)

    def loss(self, ctx: StepContext) -> Tensor:
        if ctx.clock.paper(ctx.step) < self.start or ctx.priors.depth is None:
            return ctx.model.means.sum() * 0.0
        model = ctx.model
        if self.TRAINS == "means":
            free = {"quats": model.quats.detach(), "scales": model.scales.detach(),
                    "opacities": torch.full_like(model.opacities, HARD_OPACITY).detach()}
        else:
            free = {"means": model.means.detach(), "quats": model.quats.detach(), "scales": model.scales.detach()}
        free["colors"] = torch.ones(len(model), 3)
        depth = ctx.rerender(Needs(depth=True), replace=free).depth[..., 0]  # [C, H, W] metres
        size = int(torch.randint(self.patch_min, self.patch_max + 1, (1,), generator=ctx.generator))
        total = depth.new_zeros(())
        for rendered, prior in zip(depth, ctx.priors.depth):
            total = total + self.view_loss(rendered, prior, size, ctx.clock.paper(ctx.step) >= self.smooth_start)
        return total / len(depth)

    def view_loss(self, rendered: Tensor, prior: Tensor, size: int, smooth: bool) -> Tensor:
        """One view's pass loss: rendered and prior depth maps [H, W], patch edge ``size``."""
        size = min(size, *rendered.shape)
        out = rendered.new_zeros(())
        for scope, w in (("local", self.local_weight), ("global", self.global_weight)):
            if w:
                out = out + w * margin_l2(normalized_patches(rendered, size, scope),
                                          normalized_patches(prior, size, scope), self.error_tolerance)
        if smooth and self.smooth_weight:
            out = out + self.smooth_weight * edge_aware_smoothness(rendered, prior)
        return out


@register("regularizer", "dn_hard_depth")
@dataclass(frozen=True)
class HardDepth(DepthPass):
    TRAINS: ClassVar[str] = "means"


@register("regularizer", "dn_soft_depth")
@dataclass(frozen=True)
class SoftDepth(DepthPass):
    TRAINS: ClassVar[str] = "opacities"
    start: int = 1000
