"""Pure-PyTorch tile rasterizer: the differentiable twin (and test oracle) of the kernels.

It reproduces the numerics of gsplat 1.5.3's ``rasterize_to_pixels`` forward kernel, but
evaluates each tile densely: every pixel of a tile against every Gaussian binned to it,
front to back. Gradients come from torch autograd, so the twin runs on any device and
any dtype (float64 for gradcheck). Per pixel, with (a, b, c) the conic (the inverse 2D
covariance) and delta = mean2d - (x + 0.5, y + 0.5):

    sigma = 0.5 (a dx^2 + c dy^2) + b dx dy      skipped when sigma < 0
    alpha = min(0.999, opacity exp(-sigma))      skipped when alpha < 1/255
    the pixel stops, without this Gaussian, once T (1 - alpha) <= 1e-4
    colour = sum_i alpha_i T_i c_i + T_final background,  render_alpha = 1 - T_final

Because T only decreases along the sorted list, "stopped" is a prefix property: a
Gaussian contributes iff the inclusive product of (1 - alpha) up to it is above 1e-4.
That turns the sequential loop into a cumulative product per tile.

``absgrad=True`` mirrors gsplat's AbsGS statistic: after backward, ``means2d.absgrad``
[C, N, 2] holds, per Gaussian, the sum over pixels of |dL/dmeans2d| per component. The
twin gets it from a gradient hook on the per-pixel offsets ``delta``.
"""

from __future__ import annotations

import torch
from torch import Tensor

# gsplat's thresholds (Common.h and the forward kernel).
ALPHA_MIN = 1.0 / 255.0  # a Gaussian fainter than this at a pixel is skipped
ALPHA_MAX = 0.999  # caps alpha so that 1 - alpha never reaches 0
T_MIN = 1e-4  # transmittance at which a pixel is considered opaque

# Upper bound on pixel x Gaussian pairs evaluated at once; bounds the twin's peak memory
# (about 40 bytes per pair forward, more with autograd) at a few hundred MB.
_PAIRS_PER_CHUNK = 4_000_000


def rasterize_to_pixels_torch(
    means2d: Tensor,  # [C, N, 2] pixels
    conics: Tensor,  # [C, N, 3] inverse 2D covariance (a, b, c), 1/pixels^2
    colors: Tensor,  # [C, N, D] any features
    opacities: Tensor,  # [C, N] in [0, 1]
    image_width: int,
    image_height: int,
    tile_size: int,
    isect_offsets: Tensor,  # [C, TH, TW] int32
    flatten_ids: Tensor,  # [M] int32 into the flattened [C * N]
    backgrounds: Tensor | None = None,  # [C, D]
    absgrad: bool = False,
) -> tuple[Tensor, Tensor]:
    """Alpha-composite the binned Gaussians: (render_colors [C, H, W, D], render_alphas [C, H, W, 1])."""
    C, N, D = colors.shape
    _, tile_height, tile_width = isect_offsets.shape
    n_slots = C * tile_height * tile_width
    starts = isect_offsets.reshape(-1).to(torch.int64)  # [C * TH * TW]
    ends = torch.cat([starts[1:], starts.new_tensor([flatten_ids.numel()])])
    counts = ends - starts

    if absgrad:
        means2d.absgrad = torch.zeros_like(means2d)  # type: ignore[attr-defined]
    flat = (means2d.reshape(-1, 2), conics.reshape(-1, 3), colors.reshape(-1, D), opacities.reshape(-1))

    pixels = tile_size * tile_size
    slot_colors = means2d.new_zeros(n_slots, pixels, D)
    slot_T = means2d.new_ones(n_slots, pixels)
    busy = torch.nonzero(counts > 0).flatten()
    busy = busy[torch.argsort(counts[busy])]  # similar depths share a chunk: little padding
    parts = [
        _composite_tiles(
            flat, means2d if absgrad else None, busy[chunk], starts[busy[chunk]], counts[busy[chunk]],
            flatten_ids, tile_size, tile_width, tile_height,
        )
        for chunk in _chunks(counts[busy], pixels)
    ]
    if parts:
        slot_colors = slot_colors.index_copy(0, busy, torch.cat([colour for colour, _ in parts]))
        slot_T = slot_T.index_copy(0, busy, torch.cat([T for _, T in parts]))

    if backgrounds is not None:
        camera_of_slot = torch.arange(n_slots, device=means2d.device) // (tile_height * tile_width)
        slot_colors = slot_colors + slot_T[..., None] * backgrounds[camera_of_slot][:, None, :]
    render_colors = _untile(slot_colors, C, tile_width, tile_height, tile_size, image_width, image_height)
    render_T = _untile(slot_T[..., None], C, tile_width, tile_height, tile_size, image_width, image_height)
    return render_colors, 1.0 - render_T


def _chunks(sorted_counts: Tensor, pixels: int) -> list[slice]:
    """Split tiles (sorted by Gaussian count) into runs whose padded pair count fits the budget."""
    out, begin = [], 0
    counts = sorted_counts.tolist()
    for i, depth in enumerate(counts):
        # counts are sorted, so the chunk's padded depth is its last tile's count.
        if i > begin and (i + 1 - begin) * depth * pixels > _PAIRS_PER_CHUNK:
            out.append(slice(begin, i))
            begin = i
    if begin < len(counts):
        out.append(slice(begin, len(counts)))
    return out


def _composite_tiles(
    flat: tuple[Tensor, Tensor, Tensor, Tensor],  # [C*N, 2], [C*N, 3], [C*N, D], [C*N]
    absgrad_target: Tensor | None,  # [C, N, 2] means2d that receives .absgrad, or None
    slots: Tensor,  # [S] flat (camera, tile) indices
    starts: Tensor,  # [S] first intersection of each tile
    counts: Tensor,  # [S] intersections of each tile (>= 1)
    flatten_ids: Tensor,  # [M]
    tile_size: int,
    tile_width: int,
    tile_height: int,
) -> tuple[Tensor, Tensor]:
    """Composite S tiles densely: (colour [S, P, D], final transmittance [S, P]), P = tile_size^2."""
    means2d, conics, colors, opacities = flat
    depth = int(counts.max())
    rank = torch.arange(depth, device=slots.device)
    valid = rank[None, :] < counts[:, None]  # [S, K] padding mask
    gid = flatten_ids.to(torch.int64)[(starts[:, None] + rank[None, :]).clamp(max=max(flatten_ids.numel() - 1, 0))]
    gid = torch.where(valid, gid, torch.zeros_like(gid))  # [S, K]

    pix = _tile_pixel_centres(slots, tile_size, tile_width, tile_height).to(means2d.dtype)  # [S, P, 2]
    delta = means2d[gid][:, None, :, :] - pix[:, :, None, :]  # [S, P, K, 2]
    if absgrad_target is not None and delta.requires_grad:
        delta.register_hook(_absgrad_hook(absgrad_target, gid, valid))
    dx, dy = delta[..., 0], delta[..., 1]
    conic = conics[gid][:, None]  # [S, 1, K, 3]
    sigma = 0.5 * (conic[..., 0] * dx * dx + conic[..., 2] * dy * dy) + conic[..., 1] * dx * dy
    # sigma < 0 is skipped anyway; clamping keeps exp finite there so masked gradients stay 0, not NaN.
    alpha = torch.clamp_max(opacities[gid][:, None] * torch.exp(-sigma.clamp_min(0.0)), ALPHA_MAX)  # [S, P, K]
    used = (sigma >= 0) & (alpha >= ALPHA_MIN) & valid[:, None, :]
    alpha = torch.where(used, alpha, torch.zeros_like(alpha))

    survive = torch.cumprod(1.0 - alpha.detach(), dim=-1)  # [S, P, K] transmittance after each Gaussian
    alive = survive > T_MIN
    alpha = torch.where(alive, alpha, torch.zeros_like(alpha))
    T_before = torch.cumprod(torch.cat([torch.ones_like(alpha[..., :1]), 1.0 - alpha[..., :-1]], -1), -1)
    weights = alpha * T_before  # [S, P, K]
    colour = torch.einsum("spk,skd->spd", weights, colors[gid])
    T_final = T_before[..., -1] * (1.0 - alpha[..., -1])
    return colour, T_final


def _tile_pixel_centres(slots: Tensor, tile_size: int, tile_width: int, tile_height: int) -> Tensor:
    """Pixel centres (x + 0.5, y + 0.5) [S, P, 2] of the tiles with flat (camera, tile) index ``slots``."""
    tile = slots % (tile_width * tile_height)
    origin_x = (tile % tile_width) * tile_size
    origin_y = torch.div(tile, tile_width, rounding_mode="floor") * tile_size
    local = torch.arange(tile_size, device=slots.device)
    ly, lx = torch.meshgrid(local, local, indexing="ij")
    x = origin_x[:, None] + lx.reshape(1, -1)
    y = origin_y[:, None] + ly.reshape(1, -1)
    return torch.stack([x, y], dim=-1).to(torch.float32) + 0.5


def _absgrad_hook(target: Tensor, gid: Tensor, valid: Tensor):
    """Backward hook on delta [S, P, K, 2]: add |dL/ddelta| summed over pixels into target.absgrad."""

    def hook(grad: Tensor) -> None:
        per_gauss = grad.abs().sum(dim=1) * valid[..., None]  # [S, K, 2]
        target.absgrad.view(-1, 2).index_add_(0, gid.reshape(-1), per_gauss.reshape(-1, 2).to(target.dtype))

    return hook


def _untile(
    slot_values: Tensor,  # [C * TH * TW, P, D]
    C: int,
    tile_width: int,
    tile_height: int,
    tile_size: int,
    image_width: int,
    image_height: int,
) -> Tensor:
    """Per-tile pixel blocks back to images [C, H, W, D], cropping the partial edge tiles."""
    D = slot_values.shape[-1]
    blocks = slot_values.reshape(C, tile_height, tile_width, tile_size, tile_size, D)
    images = blocks.permute(0, 1, 3, 2, 4, 5).reshape(C, tile_height * tile_size, tile_width * tile_size, D)
    return images[:, :image_height, :image_width]
