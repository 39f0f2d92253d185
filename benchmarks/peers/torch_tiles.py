"""Peer (b): the usual vectorised PyTorch tile rasterizer, on gsplat's pure-PyTorch projection.

This is how a CPU Gaussian splatting renderer is typically written without a kernel:
gsplat's reference projection (``gsplat.cuda._torch_impl``), tile binning with
``repeat_interleave``, one padded [tiles, pixels, K] alpha tensor for the whole image,
and an exclusive cumulative product for transmittance. It applies gsplat's thresholds
(alpha cap, 1/255 cut, 1e-4 stop) so that it does the same work as our kernels, and
relies on autograd for the backward pass. Single camera only.
"""

from __future__ import annotations

import torch
from gsplat.cuda._torch_impl import _fully_fused_projection, _quat_scale_to_covar_preci
from torch import Tensor


def bin_gaussians(means2d: Tensor, radii: Tensor, depths: Tensor, tile_size: int, tiles_x: int,
                  tiles_y: int) -> tuple[Tensor, Tensor]:
    """(tile id [M], Gaussian id [M]) of every tile-Gaussian overlap, sorted by tile then depth."""
    lo = torch.floor((means2d - radii) / tile_size).long()
    hi = torch.ceil((means2d + radii) / tile_size).long()
    lo[:, 0].clamp_(0, tiles_x), lo[:, 1].clamp_(0, tiles_y)
    hi[:, 0].clamp_(0, tiles_x), hi[:, 1].clamp_(0, tiles_y)
    extent = (hi - lo) * (radii > 0).all(-1, keepdim=True)
    counts = extent[:, 0] * extent[:, 1]
    gauss = torch.repeat_interleave(torch.arange(means2d.shape[0]), counts)
    local = torch.arange(gauss.numel()) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    width = extent[gauss, 0]
    tile = (lo[gauss, 1] + local // width) * tiles_x + lo[gauss, 0] + local % width
    by_depth = torch.argsort(depths[gauss], stable=True)
    by_tile = torch.argsort(tile[by_depth], stable=True)
    order = by_depth[by_tile]
    return tile[order], gauss[order]


def render(means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, colors: Tensor, viewmats: Tensor,
           Ks: Tensor, width: int, height: int, tile_size: int = 16) -> tuple[Tensor, Tensor]:
    """(image [H, W, D], alpha [H, W]) of one camera (viewmats [1, 4, 4], Ks [1, 3, 3])."""
    covars, _ = _quat_scale_to_covar_preci(quats, scales, compute_preci=False)
    radii, means2d, depths, conics, _ = _fully_fused_projection(means, covars, viewmats, Ks, width, height)
    means2d, conics, depths, radii = means2d[0], conics[0], depths[0], radii[0]
    tiles_x, tiles_y = -(-width // tile_size), -(-height // tile_size)
    n_tiles = tiles_x * tiles_y
    tile, gauss = bin_gaussians(means2d.detach(), radii, depths.detach(), tile_size, tiles_x, tiles_y)

    # Padded [n_tiles, K] table of each tile's Gaussians, front to back.
    counts = torch.bincount(tile, minlength=n_tiles)
    K = max(int(counts.max()) if counts.numel() else 0, 1)
    rank = torch.arange(tile.numel()) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    table = torch.zeros(n_tiles, K, dtype=torch.long)
    present = torch.zeros(n_tiles, K, dtype=torch.bool)
    table[tile, rank], present[tile, rank] = gauss, True

    ty, tx = torch.div(torch.arange(n_tiles), tiles_x, rounding_mode="floor"), torch.arange(n_tiles) % tiles_x
    py, px = torch.meshgrid(torch.arange(tile_size), torch.arange(tile_size), indexing="ij")
    pix = torch.stack([tx[:, None] * tile_size + px.reshape(1, -1), ty[:, None] * tile_size + py.reshape(1, -1)], -1)
    delta = means2d[table][:, None] - (pix.float() + 0.5)[:, :, None]  # [n_tiles, P, K, 2]
    con = conics[table][:, None]
    sigma = (0.5 * (con[..., 0] * delta[..., 0] ** 2 + con[..., 2] * delta[..., 1] ** 2)
             + con[..., 1] * delta[..., 0] * delta[..., 1])
    alpha = torch.clamp_max(opacities[table][:, None] * torch.exp(-sigma.clamp_min(0)), 0.999)
    keep = present[:, None] & (sigma >= 0) & (alpha >= 1 / 255)
    alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
    alpha = torch.where(torch.cumprod(1 - alpha.detach(), -1) > 1e-4, alpha, torch.zeros_like(alpha))
    T = torch.cumprod(torch.cat([torch.ones_like(alpha[..., :1]), 1 - alpha[..., :-1]], -1), -1)  # exclusive
    weights = alpha * T  # [n_tiles, P, K]
    image = torch.einsum("tpk,tkd->tpd", weights, colors[table])
    acc = weights.sum(-1)
    D = colors.shape[-1]
    image = image.reshape(tiles_y, tiles_x, tile_size, tile_size, D).permute(0, 2, 1, 3, 4)
    acc = acc.reshape(tiles_y, tiles_x, tile_size, tile_size).permute(0, 2, 1, 3)
    image = image.reshape(tiles_y * tile_size, tiles_x * tile_size, D)[:height, :width]
    acc = acc.reshape(tiles_y * tile_size, tiles_x * tile_size)[:height, :width]
    return image, acc
