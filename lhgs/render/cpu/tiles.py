"""The compiled CPU tile binning: ``isect_tiles_cpu``, bit for bit the torch ``isect_tiles``
followed by ``isect_offset_encode`` (gsplat 1.5.3's encoding, see ``lhgs.render.tiles``).

The torch version sorts every intersection key; the compiled one counts intersections per
(camera, tile), scatters them in flattened Gaussian order and sorts each tile by depth,
which gives the same stable order (``csrc/isect.cpp``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.render.cpu import extension
from lhgs.render.kernel_inputs import kernel_tensors
from lhgs.render.tiles import id_bits


@torch.no_grad()
def isect_tiles_cpu(
    means2d: Tensor,  # [C, N, 2] pixels
    radii: Tensor,  # [C, N, 2] int32 pixels, 0 = culled
    depths: Tensor,  # [C, N] metres
    tile_size: int,
    tile_width: int,
    tile_height: int,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(tiles_per_gauss [C, N] int32, isect_ids [M] int64, flatten_ids [M] int32, isect_offsets [C, TH, TW] int32)."""
    C, N = depths.shape
    if tuple(means2d.shape) != (C, N, 2) or tuple(radii.shape) != (C, N, 2):
        raise ValueError(f"isect_tiles_cpu: means2d {tuple(means2d.shape)} and radii {tuple(radii.shape)} must both "
                         f"be [{C}, {N}, 2] for depths {tuple(depths.shape)}")
    tile_bits = id_bits(C, tile_width, tile_height)
    means2d, depths = kernel_tensors(means2d, depths)
    (radii,) = kernel_tensors(radii, dtype=torch.int32)
    return tuple(extension.load().isect_tiles_cpu(means2d, radii, depths, tile_size, tile_width, tile_height,
                                                  tile_bits))
