"""DNGaussian's global-local depth normalization (Li et al., CVPR 2024; docs/paper.md §7.4) and its
margin L2, as pure functions of a rendered and a prior depth map.

The maps are cut into non-overlapping square patches of ``size`` pixels (the remainder at the
right and bottom is left out). A patch p of a map x is normalized

    local:   (x_p - mean(x_p)) / (std(x_p) + 0.01 std(patches))
    global:  (x_p - mean(x_p)) / (std(x) + 0.01 std(patches))

(std with Bessel's correction, as torch.std), so only the depth ordering inside a patch counts,
at the patch's own spread (local) or the image's (global): scale- and shift-free, which is why
the monocular prior can supervise it as it is. The margin L2 averages the squared difference
over the entries that differ by more than ``margin`` (0 when none does).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

# The share of the std of all patch entries added to the divisor: keeps a flat patch finite (DNGaussian).
STD_FLOOR = 1e-2


def patches(depth: Tensor, size: int) -> Tensor:
    """[P, size * size] non-overlapping patches of a map [H, W]."""
    return F.unfold(depth[None, None], kernel_size=size, stride=size)[0].T


def normalized_patches(depth: Tensor, size: int, scope: str) -> Tensor:
    """[P, size * size] patches of ``depth`` [H, W], normalized "local"ly or "global"ly (see above)."""
    p = patches(depth, size)
    floor = STD_FLOOR * p.reshape(-1).std()
    spread = p.std(dim=1, keepdim=True) if scope == "local" else depth.std().detach()
    return (p - p.mean(dim=1, keepdim=True)) / (spread + floor)


def margin_l2(x: Tensor, y: Tensor, margin: float) -> Tensor:
    """Mean of (x - y)^2 over the entries with |x - y| > margin; a graph-carrying 0 if none."""
    diff = x - y
    mask = diff.abs() > margin
    return torch.where(mask, diff * diff, torch.zeros_like(diff)).sum() / mask.sum().clamp_min(1)


def edge_aware_smoothness(depth: Tensor, guide: Tensor) -> Tensor:
    """sum |d depth| exp(-|d guide|) / sum exp(-|d guide|) over horizontal and vertical neighbours
    of maps [H, W] (DNGaussian's depth smoothness, guided by the prior's own edges)."""
    wx, wy = torch.exp(-(guide[:, :-1] - guide[:, 1:]).abs()), torch.exp(-(guide[:-1] - guide[1:]).abs())
    total = ((depth[:, :-1] - depth[:, 1:]).abs() * wx).sum() + ((depth[:-1] - depth[1:]).abs() * wy).sum()
    return total / (wx.sum() + wy.sum())
