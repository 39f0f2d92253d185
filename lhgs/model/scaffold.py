"""Scaffold-GS's anchors and their neural Gaussians (Lu et al., CVPR 2024; PAPER_FACTS §7;
`city-super/Scaffold-GS` `scene/gaussian_model.py`, `gaussian_renderer/__init__.py`).

Anchors sit on a voxel grid of the initial points. Each holds a feature f (32), k = 10 offsets
o_k and a 6-D log scaling l (3 for the offsets, 3 for the Gaussians). Seen from a camera, the
visible anchors' neural Gaussians are decoded by three MLPs from [f, view direction, distance]:

    opacity_k = tanh(MLP_a),   kept only where opacity_k > 0,
    colour_k = sigmoid(MLP_c),
    (s_k, q_k) = MLP_s:  scale = exp(l[3:]) sigmoid(s_k),  rotation = q_k / |q_k|,
    position_k = anchor + o_k exp(l[:3]),

each MLP Linear(32 + 4, 32) -> ReLU -> Linear. The decoded Gaussians go to the shared renderer
with plain colours. The volume regularizer is the mean product of the decoded scales.

This module is the model and its decoder; training it needs the trainer's ``model`` slot
(docs/baselines.md, Scaffold-GS†: not yet trainable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from lhgs.config import require_non_negative, require_positive
from lhgs.init.gaussians import neighbour_scales


@dataclass(frozen=True)
class ScaffoldConfig:
    # Anchor voxel edge (metres); 0: the median nearest-neighbour distance of the points
    # (Scaffold-GS's rule for voxel_size <= 0; its 0.001 default is in its scenes' units).
    voxel_size_m: float = 0.0
    # Neural Gaussians per anchor (Scaffold-GS: 10).
    n_offsets: int = 10
    # Anchor feature size and the MLPs' hidden width (Scaffold-GS: 32).
    feat_dim: int = 32

    def validate(self) -> None:
        require_non_negative(self, "voxel_size_m")
        require_positive(self, "n_offsets", "feat_dim")


@dataclass
class NeuralGaussians:
    """The decoded Gaussians of one view (M of them), renderer-ready."""

    means: Tensor  # [M, 3] world, metres
    quats: Tensor  # [M, 4] unit (w, x, y, z)
    scales: Tensor  # [M, 3] metres
    opacities: Tensor  # [M] in (0, 1)
    colors: Tensor  # [M, 3] in (0, 1)
    anchor: Tensor  # [M] index of each Gaussian's anchor
    offset: Tensor  # [M] index of its offset within the anchor


def voxel_anchors(points: np.ndarray, voxel_size_m: float) -> tuple[np.ndarray, float]:
    """(anchor centres [A, 3], voxel edge): the centres of the voxels holding points [N, 3] (metres)."""
    if voxel_size_m <= 0:
        voxel_size_m = float(np.median(neighbour_scales(points, 1, 1e-6)))
    cells = np.unique(np.floor(points / voxel_size_m).astype(np.int64), axis=0)
    return (cells + 0.5) * voxel_size_m, voxel_size_m


def _mlp(inputs: int, hidden: int, outputs: int, last: nn.Module | None) -> nn.Sequential:
    layers = [nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, outputs)]
    return nn.Sequential(*layers, *([last] if last is not None else []))


class ScaffoldModel(nn.Module):
    """Anchors [A] with offsets [A, k, 3], features [A, F], log scalings [A, 6] and the three MLPs."""

    def __init__(self, anchors: np.ndarray, voxel_size_m: float, cfg: ScaffoldConfig = ScaffoldConfig()):
        super().__init__()
        A, k, F = len(anchors), cfg.n_offsets, cfg.feat_dim
        self.cfg = cfg
        self.anchors = nn.Parameter(torch.as_tensor(anchors, dtype=torch.float32), requires_grad=False)  # lr 0
        self.offsets = nn.Parameter(torch.zeros(A, k, 3))
        self.features = nn.Parameter(torch.zeros(A, F))
        # Scaffold-GS starts every anchor scale at the neighbour distance; the voxel edge here.
        self.log_scaling = nn.Parameter(torch.full((A, 6), float(np.log(voxel_size_m))))
        self.mlp_opacity = _mlp(F + 4, F, k, nn.Tanh())
        self.mlp_cov = _mlp(F + 4, F, 7 * k, None)
        self.mlp_color = _mlp(F + 4, F, 3 * k, nn.Sigmoid())

    def __len__(self) -> int:
        return int(self.anchors.shape[0])

    def decode(self, camera_centre: Tensor, visible: Tensor | None = None) -> NeuralGaussians:
        """The neural Gaussians seen from ``camera_centre`` [3] (world, metres) of the anchors in
        ``visible`` [A] bool (None: all), those with a positive opacity only."""
        idx = torch.arange(len(self)) if visible is None else visible.nonzero().squeeze(1)
        anchors = self.anchors[idx]
        view = anchors - camera_centre[None]
        dist = view.norm(dim=1, keepdim=True).clamp_min(1e-12)
        inputs = torch.cat([self.features[idx], view / dist, dist], dim=1)  # [V, F + 4]
        k = self.cfg.n_offsets
        opacity = self.mlp_opacity(inputs).reshape(-1)  # [V k]
        keep = opacity > 0  # Scaffold-GS's mask: a Gaussian with tanh <= 0 is not rendered
        colour = self.mlp_color(inputs).reshape(-1, 3)[keep]
        cov = self.mlp_cov(inputs).reshape(-1, 7)[keep]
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


def volume_regularizer(gaussians: NeuralGaussians) -> Tensor:
    """Scaffold-GS's volume term: the mean product of the decoded scales (metres^3; weight 0.01)."""
    if len(gaussians.scales) == 0:
        return gaussians.scales.sum() * 0.0
    return gaussians.scales.prod(dim=1).mean()
