"""Scaffold-GS's anchors and their neural Gaussians (``model`` entry ``scaffold``; Lu et al.,
CVPR 2024; docs/paper.md §7.2; `city-super/Scaffold-GS` `scene/gaussian_model.py`,
`gaussian_renderer/__init__.py`, `arguments/__init__.py`).

Anchors sit on a voxel grid of the initial points. Each holds a feature f (32), k = 10 offsets
o_k and a 6-D log scaling l (3 for the offsets, 3 for the Gaussians). Seen from a camera, the
visible anchors' neural Gaussians are decoded by three MLPs from [f, view direction, distance]:

    opacity_k = tanh(MLP_a),   kept only where opacity_k > 0,
    colour_k = sigmoid(MLP_c),
    (s_k, q_k) = MLP_s:  scale = exp(l[3:]) sigmoid(s_k),  rotation = q_k / |q_k|,
    position_k = anchor + o_k exp(l[:3]),

each MLP Linear(32 + 4, 32) -> ReLU -> Linear. The decoded Gaussians go to the shared renderer
with plain colours, one view at a time (they depend on the view). Anchor positions are fixed
(Scaffold-GS's position lr is 0); anchors grow and shrink only through ``lhgs.strategy.anchor``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from lhgs.config import require_non_negative, require_positive
from lhgs.init.gaussians import SH_C0, GaussianParams, neighbour_scales
from lhgs.model.base import Renderables
from lhgs.model.gaussians import OptimConfig, exponential_lr
from lhgs.registry import register
from lhgs.render.colour.normals import camera_centres

ROW_NAMES = ("anchors", "offsets", "features", "log_scaling")
MLP_NAMES = ("opacity", "cov", "color")


@register("model", "scaffold")
@dataclass(frozen=True)
class ScaffoldConfig:
    # Anchor voxel edge (metres); 0: chosen by ``match_point_budget``.
    voxel_size_m: float = 0.0
    # With voxel_size_m = 0: true, the finest edge giving at most (init points / n_offsets)
    # anchors, so that Scaffold-GS† starts with as many Gaussians as every other method (the
    # comparison's budget; decisions.md); false, Scaffold-GS's own rule, the median
    # nearest-neighbour distance of the points (its 0.001 default is in its scenes' units).
    match_point_budget: bool = True
    # Neural Gaussians per anchor (Scaffold-GS: 10).
    n_offsets: int = 10
    # Anchor feature size and the MLPs' hidden width (Scaffold-GS: 32).
    feat_dim: int = 32
    # Learning rates (Scaffold-GS's arguments): offsets decay exponentially over the run, times
    # the scene scale, as its position-like lrs; the MLPs decay from the first to the second.
    offsets_lr: float = 0.01
    offsets_lr_final: float = 1e-4
    features_lr: float = 0.0075
    scaling_lr: float = 0.007
    mlp_opacity_lr: float = 0.002
    mlp_opacity_lr_final: float = 2e-5
    mlp_cov_lr: float = 0.004
    mlp_cov_lr_final: float = 0.004
    mlp_color_lr: float = 0.008
    mlp_color_lr_final: float = 5e-5

    def validate(self) -> None:
        require_non_negative(self, "voxel_size_m")
        require_positive(self, "n_offsets", "feat_dim", "offsets_lr", "offsets_lr_final", "features_lr",
                         "scaling_lr", "mlp_opacity_lr", "mlp_opacity_lr_final", "mlp_cov_lr", "mlp_cov_lr_final",
                         "mlp_color_lr", "mlp_color_lr_final")

    def build(self, start: GaussianParams, optim: OptimConfig, scene_scale: float) -> ScaffoldModel:
        points = start.means.detach().cpu().numpy().astype(np.float64)
        budget = max(1, len(points) // self.n_offsets) if self.match_point_budget else None
        anchors, size = voxel_anchors(points, self.voxel_size_m, budget)
        return ScaffoldModel(anchors, size, self, scene_scale, optim.eps)


@dataclass
class NeuralGaussians:
    """The decoded Gaussians of one view (M of them), renderer-ready."""

    means: Tensor  # [M, 3] world, metres
    quats: Tensor  # [M, 4] unit (w, x, y, z)
    scales: Tensor  # [M, 3] metres
    opacities: Tensor  # [M] in (0, 1)
    colors: Tensor  # [M, 3] display colours in (0, 1)
    anchor: Tensor  # [M] index of each Gaussian's anchor
    offset: Tensor  # [M] index of its offset within the anchor


def voxel_anchors(points: np.ndarray, voxel_size_m: float, max_anchors: int | None = None) -> tuple[np.ndarray, float]:
    """(anchor centres [A, 3], voxel edge m): the centres of the voxels holding points [N, 3] (metres).

    ``voxel_size_m`` <= 0: with ``max_anchors``, the finest edge (to 1 %) at which at most that
    many voxels are occupied; without, the median nearest-neighbour distance."""
    if voxel_size_m <= 0:
        voxel_size_m = float(np.median(neighbour_scales(points, 1, 1e-6)))
        if max_anchors is not None and len(points):
            voxel_size_m = _budget_edge(points, voxel_size_m, max_anchors)
    return _occupied(points, voxel_size_m), voxel_size_m


def _occupied(points: np.ndarray, edge: float) -> np.ndarray:
    cells = np.unique(np.floor(points / edge).astype(np.int64), axis=0)
    return (cells + 0.5) * edge


def _budget_edge(points: np.ndarray, finest: float, max_anchors: int) -> float:
    """The smallest edge >= ``finest`` with at most ``max_anchors`` occupied voxels (bisection in log)."""
    lo, hi = finest, float(np.ptp(points, axis=0).max()) + finest
    if len(_occupied(points, lo)) <= max_anchors:
        return lo
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if len(_occupied(points, mid)) > max_anchors else (lo, mid)
    return hi


def _mlp(inputs: int, hidden: int, outputs: int, last: nn.Module | None) -> nn.Sequential:
    layers = [nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, outputs)]
    return nn.Sequential(*layers, *([last] if last is not None else []))


class ScaffoldModel:
    """Anchors [A, 3] (fixed) with offsets [A, k, 3], features [A, F], log scalings [A, 6] as rows
    (``params``, one Adam each), and the three MLPs (one Adam, a group per MLP)."""

    def __init__(self, anchors: np.ndarray, voxel_size_m: float, cfg: ScaffoldConfig = ScaffoldConfig(),
                 scene_scale: float = 1.0, eps: float = 1e-15):
        A, k, F = len(anchors), cfg.n_offsets, cfg.feat_dim
        self.cfg, self.voxel_size_m, self.scene_scale = cfg, voxel_size_m, scene_scale
        anchors_t = torch.as_tensor(anchors, dtype=torch.float32).reshape(-1, 3)
        # Scaffold-GS starts each anchor's six scales at its neighbour distance, offsets and
        # features at zero.
        spacing = neighbour_scales(np.asarray(anchors, dtype=np.float64).reshape(-1, 3), 3, voxel_size_m * 1e-3)
        log_scaling = torch.log(torch.as_tensor(spacing, dtype=torch.float32))[:, None].repeat(1, 6)
        self.params: dict[str, Tensor] = {
            "anchors": anchors_t,
            "offsets": nn.Parameter(torch.zeros(A, k, 3)),
            "features": nn.Parameter(torch.zeros(A, F)),
            "log_scaling": nn.Parameter(log_scaling.reshape(A, 6)),
        }
        self.mlps = nn.ModuleDict({
            "opacity": _mlp(F + 4, F, k, nn.Tanh()),
            "cov": _mlp(F + 4, F, 7 * k, None),
            "color": _mlp(F + 4, F, 3 * k, nn.Sigmoid()),
        })
        lrs = {"offsets": cfg.offsets_lr * scene_scale, "features": cfg.features_lr, "log_scaling": cfg.scaling_lr}
        self.optimizers = {
            name: torch.optim.Adam([{"params": [self.params[name]], "lr": lr, "name": name}], eps=eps, fused=True)
            for name, lr in lrs.items()
        }
        groups = [{"params": list(self.mlps[n].parameters()), "lr": getattr(cfg, f"mlp_{n}_lr"), "name": n}
                  for n in MLP_NAMES]
        self.optimizers["mlp"] = torch.optim.Adam(groups, eps=eps, fused=True)

    # Rows ----------------------------------------------------------------------------------
    @property
    def anchors(self) -> Tensor:  # [A, 3] world, metres
        return self.params["anchors"]

    @property
    def offsets(self) -> Tensor:  # [A, k, 3] in units of the offset scaling
        return self.params["offsets"]

    @property
    def features(self) -> Tensor:  # [A, F]
        return self.params["features"]

    @property
    def log_scaling(self) -> Tensor:  # [A, 6] log metres
        return self.params["log_scaling"]

    @property
    def n_anchors(self) -> int:
        return int(self.anchors.shape[0])

    def __len__(self) -> int:
        return self.n_anchors * self.cfg.n_offsets

    def positions(self) -> Tensor:
        """[A, k, 3] every neural Gaussian's position (world, metres), whatever its opacity."""
        return self.anchors[:, None] + self.offsets * torch.exp(self.log_scaling[:, None, :3])

    # Decoding ------------------------------------------------------------------------------
    def visible(self, viewmat: Tensor, K: Tensor, width: int, height: int) -> Tensor:
        """[A] bool: anchors in front of the camera whose projection lies within the image grown by
        half its size on each side (Scaffold-GS prefilters with the rasterizer's footprints; the
        margin stands in for the offsets' reach)."""
        cam = self.anchors @ viewmat[:3, :3].T + viewmat[:3, 3]  # [A, 3]
        z = cam[:, 2]
        uv = cam[:, :2] / z.clamp_min(1e-6)[:, None] * K.diagonal()[:2] + K[:2, 2]
        inside = ((uv[:, 0] > -0.5 * width) & (uv[:, 0] < 1.5 * width)
                  & (uv[:, 1] > -0.5 * height) & (uv[:, 1] < 1.5 * height))
        return (z > 0.01) & inside

    def decode(self, camera_centre: Tensor, visible: Tensor | None = None) -> NeuralGaussians:
        """The neural Gaussians seen from ``camera_centre`` [3] (world, metres) of the anchors in
        ``visible`` [A] bool (None: all), those with a positive opacity only."""
        idx = torch.arange(self.n_anchors) if visible is None else visible.nonzero().squeeze(1)
        anchors = self.anchors[idx]
        view = anchors - camera_centre[None]
        dist = view.norm(dim=1, keepdim=True).clamp_min(1e-12)
        inputs = torch.cat([self.features[idx], view / dist, dist], dim=1)  # [V, F + 4]
        k = self.cfg.n_offsets
        opacity = self.mlps["opacity"](inputs).reshape(-1)  # [V k]
        keep = opacity > 0  # Scaffold-GS's mask: a Gaussian with tanh <= 0 is not rendered
        colour = self.mlps["color"](inputs).reshape(-1, 3)[keep]
        cov = self.mlps["cov"](inputs).reshape(-1, 7)[keep]
        scaling = torch.exp(self.log_scaling[idx]).repeat_interleave(k, dim=0)[keep]  # [M, 6]
        offsets = self.offsets[idx].reshape(-1, 3)[keep] * scaling[:, :3]
        quats = cov[:, 3:]
        return NeuralGaussians(
            means=anchors.repeat_interleave(k, dim=0)[keep] + offsets,
            quats=quats / quats.norm(dim=1, keepdim=True).clamp_min(1e-12),
            scales=scaling[:, 3:] * torch.sigmoid(cov[:, :3]),
            opacities=opacity[keep],
            colors=colour,
            anchor=idx.repeat_interleave(k)[keep],
            offset=torch.arange(k).repeat(len(idx))[keep],
        )

    def renderables(self, viewmats: Tensor, Ks: Tensor, width: int, height: int, sh_degree: int, cpu: bool,
                    replace: dict[str, Tensor] | None = None) -> list[Renderables]:
        """One group per view, decoded from its camera centre; its meta carries the decoded
        ``neural`` Gaussians and the ``visible_anchors`` mask [A] (the anchor strategy's statistics)."""
        if replace:
            raise ValueError(f"model scaffold decodes its Gaussians per view; "
                             f"it cannot render with {sorted(replace)} replaced")
        centres = camera_centres(viewmats.detach())  # [C, 3]
        groups = []
        for c in range(len(viewmats)):
            visible = self.visible(viewmats[c].detach(), Ks[c], width, height)
            g = self.decode(centres[c], visible)
            groups.append(Renderables(slice(c, c + 1), g.means, g.quats, g.scales, g.opacities, g.colors, None,
                                      meta={"neural": g, "visible_anchors": visible}))
        return groups

    # Optimisation --------------------------------------------------------------------------
    def tensors(self) -> dict[str, Tensor]:
        rows = {f"params.{k}": self.params[k] for k in ROW_NAMES if k != "anchors"}
        return {**rows, **{f"mlp.{k}": p for k, p in self.mlps.named_parameters()}}

    def guarded(self) -> dict[str, Tensor]:
        return {**self.tensors(), "anchors": self.anchors}

    def schedule(self, progress: float) -> None:
        cfg = self.cfg
        for group in self.optimizers["offsets"].param_groups:
            group["lr"] = exponential_lr(cfg.offsets_lr, cfg.offsets_lr_final, progress) * self.scene_scale
        for group in self.optimizers["mlp"].param_groups:
            n = group["name"]
            group["lr"] = exponential_lr(getattr(cfg, f"mlp_{n}_lr"), getattr(cfg, f"mlp_{n}_lr_final"), progress)

    def active_sh_degree(self, paper_step: float) -> int:
        return 0  # colours come from the colour MLP

    def step(self, visible: Tensor | None = None, out_of_view: frozenset[str] = frozenset()) -> None:
        for opt in self.optimizers.values():
            opt.step()

    def zero_grad(self) -> None:
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)

    def export_params(self, camera_centre: Tensor) -> dict[str, Tensor]:
        """Every anchor's neural Gaussians decoded from ``camera_centre`` [3], as raw 3DGS parameters
        (log scales, logit opacities, the colour as the SH DC term, no higher bands)."""
        with torch.no_grad():
            g = self.decode(camera_centre)
            return {
                "means": g.means, "quats": g.quats, "scales": torch.log(g.scales),
                "opacities": torch.logit(g.opacities.clamp(1e-6, 1 - 1e-6)),
                "sh0": ((g.colors - 0.5) / SH_C0)[:, None, :], "shN": g.colors.new_zeros(len(g.colors), 0, 3),
            }


def volume_regularizer(gaussians: NeuralGaussians) -> Tensor:
    """Scaffold-GS's volume term: the mean product of the decoded scales (metres^3; weight 0.01)."""
    if len(gaussians.scales) == 0:
        return gaussians.scales.sum() * 0.0
    return gaussians.scales.prod(dim=1).mean()
