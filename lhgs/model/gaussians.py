"""The Gaussian model (``model`` entry ``gaussians``): raw parameters, their activations, and one
Adam per parameter. Every view renders the same Gaussians."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch
from torch import Tensor

from lhgs.config import neutral_field, require_positive
from lhgs.init.gaussians import GaussianParams
from lhgs.model.base import Renderables
from lhgs.model.visible_adam import RowRuns, VisibleAdam, compile_visible_adam, step_visible
from lhgs.registry import register
from lhgs.render.colour.normals import camera_centres
from lhgs.render.colour.sh_fused import sh_colors

PARAM_NAMES = ("means", "quats", "scales", "opacities", "sh0", "shN")


@dataclass(frozen=True)
class OptimConfig:
    """3DGS learning rates (docs/paper.md §7.1, gsplat's simple_trainer). Milestones are on the paper's
    30k-step clock; the trainer maps them to the profile's length."""

    # Position lr at the start and end of an exponential decay over the whole run, times the
    # scene scale (3DGS multiplies by the camera extent; gsplat by its scene scale).
    means_lr: float = 1.6e-4
    means_lr_final: float = 1.6e-6
    # gsplat's and most releases' scaling lr (graphdeco's commit 01f0874 has 1e-3).
    scales_lr: float = 5e-3
    quats_lr: float = 1e-3
    opacities_lr: float = 5e-2
    sh0_lr: float = 2.5e-3
    # Higher SH bands learn 20x slower than the DC term (3DGS).
    shN_lr: float = 2.5e-3 / 20
    # Adam's eps: 3DGS and gsplat use 1e-15 (a larger eps slows the tiny position updates).
    eps: float = 1e-15
    # One SH degree more every this many paper steps, up to the model's degree (3DGS: 1000).
    sh_degree_interval: int = 1000
    # Advance Adam only for the Gaussians the step's views saw (gsplat's visible_adam): less
    # memory traffic, other results, so an option with its own study. lhgs.model.visible_adam.
    visible_adam: bool = neutral_field(False)
    # With visible_adam: also advance every row of the parameters a per-Gaussian loss term gives a
    # gradient out of view (LighthouseGS's flatness: every scale), as plain Adam does.
    visible_adam_terms: bool = neutral_field(False)

    def validate(self) -> None:
        if self.visible_adam_terms and not self.visible_adam:
            raise ValueError("visible_adam_terms = true needs visible_adam = true")
        require_positive(self, "means_lr", "means_lr_final", "scales_lr", "quats_lr", "opacities_lr", "sh0_lr",
                         "shN_lr", "eps", "sh_degree_interval")


@register("model", "gaussians")
@dataclass(frozen=True)
class PlainGaussians:
    """3DGS's explicit Gaussians, one row of parameters each (every method but Scaffold-GS)."""

    def validate(self) -> None:
        pass

    def build(self, start: GaussianParams, optim: OptimConfig, scene_scale: float) -> GaussianModel:
        return GaussianModel.from_params(start, optim, scene_scale)


class GaussianModel:
    """N Gaussians as raw leaf tensors (``params``) and one Adam each (``optimizers``).

    Raw forms: ``scales`` are log standard deviations (metres), ``opacities`` logits, ``quats``
    unnormalised (w, x, y, z). The set of Gaussians changes only through ``lhgs.model.surgery``.
    """

    def __init__(self, params: dict[str, Tensor], optim: OptimConfig, scene_scale: float, sh_degree: int):
        self.params = params
        self.optim_cfg = optim
        self.scene_scale = scene_scale
        self.sh_degree = sh_degree
        lrs = self.base_lrs()
        if optim.visible_adam:
            compile_visible_adam(len(params))  # here, before the run's clock starts
        # fused Adam runs all of a tensor's update in one compiled pass on the CPU too.
        adam = VisibleAdam if optim.visible_adam else functools.partial(torch.optim.Adam, fused=True)
        self.optimizers = {name: adam([{"params": [p], "lr": lrs[name], "name": name}], eps=optim.eps)
                           for name, p in params.items()}

    @classmethod
    def from_params(cls, init: GaussianParams, optim: OptimConfig, scene_scale: float) -> GaussianModel:
        raw = {
            "means": init.means,
            "quats": init.quats,
            "scales": torch.log(init.scales),
            "opacities": torch.logit(init.opacities),
            "sh0": init.sh0,
            "shN": init.shN,
        }
        params = {k: torch.nn.Parameter(v.detach().clone().float().contiguous()) for k, v in raw.items()}
        return cls(params, optim, scene_scale, sh_degree_of(init.shN))

    def __len__(self) -> int:
        return int(self.params["means"].shape[0])

    def base_lrs(self) -> dict[str, float]:
        cfg = self.optim_cfg
        return {
            "means": cfg.means_lr * self.scene_scale, "quats": cfg.quats_lr, "scales": cfg.scales_lr,
            "opacities": cfg.opacities_lr, "sh0": cfg.sh0_lr, "shN": cfg.shN_lr,
        }

    # Activations ---------------------------------------------------------------------------
    @property
    def means(self) -> Tensor:  # [N, 3] metres
        return self.params["means"]

    @property
    def quats(self) -> Tensor:  # [N, 4] (w, x, y, z), normalised by the renderer
        return self.params["quats"]

    @property
    def scales(self) -> Tensor:  # [N, 3] metres
        return torch.exp(self.params["scales"])

    @property
    def opacities(self) -> Tensor:  # [N] in (0, 1)
        return torch.sigmoid(self.params["opacities"])

    @property
    def colors(self) -> Tensor:  # [N, K, 3] SH coefficients
        return torch.cat([self.params["sh0"], self.params["shN"]], dim=1)

    def renderables(self, viewmats: Tensor, Ks: Tensor, width: int, height: int, sh_degree: int, cpu: bool,
                    replace: dict[str, Tensor] | None = None) -> list[Renderables]:
        """One group for every view. ``replace`` swaps activated tensors (``means``, ``quats``,
        ``scales``, ``opacities``; ``colors`` [N, 3] plain colours), as DNGaussian's depth passes
        render detached or fixed ones. On the compiled backend the SH colours come from the fused
        kernel (``sh_fused``), evaluated per view [C, N, 3]."""
        given = replace or {}
        means, quats = given.get("means", self.means), given.get("quats", self.quats)
        scales, opacities = given.get("scales", self.scales), given.get("opacities", self.opacities)
        if "colors" in given:
            colors, degree = given["colors"], None
        elif cpu:
            colors, degree = (sh_colors(self.params["sh0"], self.params["shN"], sh_degree, means,
                                        camera_centres(viewmats)), None)
        else:
            colors, degree = self.colors, sh_degree
        return [Renderables(slice(0, len(viewmats)), means, quats, scales, opacities, colors, degree)]

    def tensors(self) -> dict[str, Tensor]:
        return {f"params.{k}": v for k, v in self.params.items()}

    def guarded(self) -> dict[str, Tensor]:
        return {**self.tensors(), "means": self.means, "quats": self.quats, "scales": self.scales,
                "opacities": self.opacities}

    def export_params(self, camera_centre: Tensor) -> dict[str, Tensor]:
        return self.params

    def active_sh_degree(self, paper_step: float) -> int:
        """SH degree in use at ``paper_step`` (a step on the paper's 30k clock)."""
        return min(self.sh_degree, int(paper_step // self.optim_cfg.sh_degree_interval))

    # Optimisation --------------------------------------------------------------------------
    def schedule(self, progress: float) -> None:
        """Exponential position-lr decay from ``means_lr`` to ``means_lr_final`` over progress in [0, 1]."""
        cfg = self.optim_cfg
        for group in self.optimizers["means"].param_groups:
            group["lr"] = exponential_lr(cfg.means_lr, cfg.means_lr_final, progress) * self.scene_scale

    def zero_grad(self) -> None:
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)

    def step(self, visible: Tensor | None = None, out_of_view: frozenset[str] = frozenset()) -> None:
        cfg = self.optim_cfg
        if cfg.visible_adam:
            seen = RowRuns.of(visible, len(self))
            every = out_of_view if cfg.visible_adam_terms else frozenset()
            step_visible(list(self.optimizers.values()), [None if name in every else seen for name in self.optimizers])
            return
        for opt in self.optimizers.values():
            opt.step()

    def state_dict(self) -> dict[str, Tensor]:
        return {k: v.detach().clone() for k, v in self.params.items()}


def exponential_lr(start: float, end: float, progress: float) -> float:
    """3DGS's exponential decay from ``start`` to ``end`` over progress in [0, 1] (clamped)."""
    return start * (end / start) ** min(max(progress, 0.0), 1.0)


def sh_degree_of(shN: Tensor) -> int:
    """The SH degree of a table of higher bands ``shN`` [N, (degree + 1)^2 - 1, 3]."""
    return int(round((shN.shape[1] + 1) ** 0.5)) - 1
