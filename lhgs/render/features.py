"""Packing of everything a render mode asks for into one feature tensor, and unpacking.

One raster pass composites colour, normal and depth channels together, in the layout
[colour (D) | normal (3) | depth (1)], each optional. Backgrounds apply to colour only;
normal and depth channels composite over 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

# gsplat's guard for the expected depth: alpha is clamped to this before dividing.
ED_ALPHA_MIN = 1e-10
# Pixels whose composited normal is shorter than this stay the zero vector.
NORMAL_NORM_MIN = 1e-8


@dataclass(frozen=True)
class FeatureLayout:
    n_color: int  # colour channels (0 for "D" / "ED")
    with_normals: bool
    depth: str | None  # None, "D" (accumulated) or "ED" (expected)

    @staticmethod
    def of(render_mode: str, n_color: int, with_normals: bool) -> FeatureLayout:
        depth = render_mode.split("+")[-1] if "D" in render_mode else None
        return FeatureLayout(n_color if "RGB" in render_mode else 0, with_normals, depth)

    @property
    def n_channels(self) -> int:
        return self.n_color + 3 * self.with_normals + (self.depth is not None)


def compose_features(
    layout: FeatureLayout,
    base: Tensor,  # [C, N] any per-camera, per-Gaussian tensor: gives shape, dtype, device
    colors: Tensor | None,  # [C, N, D]
    normals: Tensor | None,  # [C, N, 3] camera frame
    depths: Tensor | None,  # [C, N] metres
    backgrounds: Tensor | None,  # [C, D]
) -> tuple[Tensor, Tensor | None]:
    """Features [C, N, F] and their backgrounds [C, F] (None when no background is given)."""
    parts = []
    if layout.n_color:
        parts.append(colors)
    if layout.with_normals:
        parts.append(normals)
    if layout.depth is not None:
        parts.append(depths[..., None])
    features = torch.cat(parts, dim=-1) if parts else base.new_zeros(base.shape + (0,))
    if backgrounds is None:
        return features, None
    bg = features.new_zeros(features.shape[0], features.shape[-1])
    if layout.n_color:
        bg = torch.cat([backgrounds, bg[:, layout.n_color:]], dim=-1)
    return features, bg


def split_features(
    layout: FeatureLayout,
    rendered: Tensor,  # [C, H, W, F]
    alphas: Tensor,  # [C, H, W, 1]
) -> tuple[Tensor, Tensor | None]:
    """Output image [C, H, W, D (+1)] (colour then depth, as gsplat) and unit normals [C, H, W, 3] or None.

    Normals are L2-normalised per pixel (GaussianPro), so they read as directions even
    where coverage is partial; uncovered pixels stay 0.
    """
    image = rendered[..., : layout.n_color]
    normals = None
    if layout.with_normals:
        raw = rendered[..., layout.n_color : layout.n_color + 3]
        normals = F.normalize(raw, dim=-1, eps=NORMAL_NORM_MIN)
    if layout.depth is not None:
        depth = rendered[..., -1:]
        if layout.depth == "ED":
            depth = depth / alphas.clamp(min=ED_ALPHA_MIN)
        image = torch.cat([image, depth], dim=-1)
    return image, normals
