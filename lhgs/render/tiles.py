"""Tile binning: which 16x16 pixel tiles each projected Gaussian touches, in depth order.

The encoding copies gsplat 1.5.3 (``isect_tiles`` / ``isect_offset_encode``) bit for bit
so that our raster backends and gsplat's CUDA kernels consume the same lists:

    isect_id = (camera_id << (32 + tile_bits)) | (tile_id << 32) | float32_bits(depth)

with ``tile_bits = (tile_width * tile_height).bit_length()``. Positive float32 depths
compare like their bit patterns, so one integer sort orders intersections by camera, then
tile, then depth. The sort is stable, so equal keys keep the flattened Gaussian order
(as CUB's radix sort in gsplat does).
"""

from __future__ import annotations

import torch
from torch import Tensor

# Side of a square raster tile in pixels (gsplat's default; the CPU kernel assumes it too).
TILE_SIZE = 16


def tile_grid(width: int, height: int, tile_size: int = TILE_SIZE) -> tuple[int, int]:
    """Number of tiles (tile_width, tile_height) that cover a width x height image."""
    return (width + tile_size - 1) // tile_size, (height + tile_size - 1) // tile_size


def id_bits(n_cameras: int, tile_width: int, tile_height: int) -> int:
    """Bits of the tile id; checks that camera and tile ids fit in the key's upper 32 bits."""
    tile_bits = (tile_width * tile_height).bit_length()
    camera_bits = n_cameras.bit_length()
    if camera_bits + tile_bits > 32:
        raise ValueError(
            f"isect_tiles: {n_cameras} cameras x {tile_width * tile_height} tiles do not fit in the "
            "32-bit camera/tile part of the intersection key; render fewer cameras per call"
        )
    return tile_bits


@torch.no_grad()
def tile_rectangles(
    means2d: Tensor,  # [C, N, 2] pixels
    radii: Tensor,  # [C, N, 2] int32 pixels, 0 = culled
    tile_size: int,
    tile_width: int,
    tile_height: int,
) -> tuple[Tensor, Tensor]:
    """Inclusive lower and exclusive upper tile corners [C, N, 2] (x, y) of each footprint.

    The footprint is the pixel rectangle [mean - radius, mean + radius]; the division is
    done in float32 like gsplat so that tile membership matches its kernel exactly.
    """
    centre = means2d.detach().float() / tile_size
    half = radii.float() / tile_size
    limit = torch.tensor([tile_width, tile_height], device=means2d.device, dtype=torch.int64)
    lo = torch.floor(centre - half).to(torch.int64).clamp(min=0)
    hi = torch.ceil(centre + half).to(torch.int64).clamp(min=0)
    return torch.minimum(lo, limit), torch.minimum(hi, limit)


@torch.no_grad()
def isect_tiles(
    means2d: Tensor,  # [C, N, 2] pixels
    radii: Tensor,  # [C, N, 2] int32 pixels, 0 = culled
    depths: Tensor,  # [C, N] metres (z in the camera frame)
    tile_size: int,
    tile_width: int,
    tile_height: int,
) -> tuple[Tensor, Tensor, Tensor]:
    """Tile-Gaussian intersections sorted by (camera, tile, depth).

    Returns ``tiles_per_gauss`` [C, N] int32, ``isect_ids`` [M] int64 (sorted) and
    ``flatten_ids`` [M] int32 indexing the flattened [C * N] Gaussians.
    """
    C, N = depths.shape
    device = means2d.device
    tile_bits = id_bits(C, tile_width, tile_height)
    lo, hi = tile_rectangles(means2d, radii, tile_size, tile_width, tile_height)
    extent = hi - lo  # [C, N, 2]
    alive = (radii > 0).all(dim=-1)
    counts = (extent[..., 0] * extent[..., 1] * alive).reshape(-1)  # [C * N]

    gauss = torch.repeat_interleave(torch.arange(C * N, device=device), counts)  # [M]
    first = torch.cumsum(counts, 0) - counts
    local = torch.arange(gauss.numel(), device=device) - first[gauss]
    row_len = extent.reshape(-1, 2)[gauss, 0]
    lo_flat = lo.reshape(-1, 2)[gauss]
    tile_x = lo_flat[:, 0] + local % row_len
    tile_y = lo_flat[:, 1] + torch.div(local, row_len, rounding_mode="floor")
    tile_id = tile_y * tile_width + tile_x

    camera = torch.div(gauss, max(N, 1), rounding_mode="floor")
    depth_bits = depths.detach().float().reshape(-1).view(torch.int32).to(torch.int64) & 0xFFFFFFFF
    keys = (camera << (32 + tile_bits)) | (tile_id << 32) | depth_bits[gauss]
    isect_ids, order = torch.sort(keys, stable=True)
    flatten_ids = gauss[order].to(torch.int32)
    return counts.reshape(C, N).to(torch.int32), isect_ids, flatten_ids


@torch.no_grad()
def isect_offset_encode(isect_ids: Tensor, n_cameras: int, tile_width: int, tile_height: int) -> Tensor:
    """Index of the first intersection of every (camera, tile): [C, TH, TW] int32.

    A tile's intersections are ``isect_ids[offsets[c, y, x] : next offset]``, where the
    next offset after the last tile of the last camera is ``len(isect_ids)``.
    """
    n_tiles = tile_width * tile_height
    tile_bits = id_bits(n_cameras, tile_width, tile_height)
    upper = isect_ids >> 32
    linear = (upper >> tile_bits) * n_tiles + (upper & ((1 << tile_bits) - 1))
    slots = torch.arange(n_cameras * n_tiles, device=isect_ids.device, dtype=torch.int64)
    offsets = torch.searchsorted(linear, slots)
    return offsets.to(torch.int32).reshape(n_cameras, tile_height, tile_width)
