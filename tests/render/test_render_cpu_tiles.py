"""The compiled tile binning against the torch one (``lhgs.render.tiles``): bit for bit."""

from __future__ import annotations

import pytest
import torch

from lhgs.render.cpu.tiles import isect_tiles_cpu
from lhgs.render.tiles import TILE_SIZE, isect_offset_encode, isect_tiles, tile_grid


def footprints(C: int, N: int, W: int, H: int, seed: int, max_radius_px: int = 25):
    """Random footprints, some off-image or culled, with depth ties that only the flattened order breaks."""
    g = torch.Generator().manual_seed(seed)
    means2d = torch.rand(C, N, 2, generator=g) * torch.tensor([W + 40.0, H + 40.0]) - 20.0
    radii = torch.randint(0, max_radius_px, (C, N, 2), generator=g).to(torch.int32)
    radii[0, :6] = 0  # culled
    radii[-1, :3, 0] = 0  # half-culled counts as culled
    depths = torch.rand(C, N, generator=g) * 5 + 0.1
    depths[:, 1::7] = depths[:, ::7][:, : depths[:, 1::7].shape[1]]  # ties within and across tiles
    return means2d, radii, depths, *tile_grid(W, H)


def torch_binning(means2d, radii, depths, tw, th):
    tiles_per_gauss, isect_ids, flatten_ids = isect_tiles(means2d, radii, depths, TILE_SIZE, tw, th)
    return tiles_per_gauss, isect_ids, flatten_ids, isect_offset_encode(isect_ids, depths.shape[0], tw, th)


@pytest.mark.parametrize(
    "C, N, W, H, seed, max_radius_px",
    [(1, 300, 64, 48, 0, 25), (3, 200, 70, 50, 1, 25), (2, 100, 33, 17, 2, 3), (2, 50, 160, 120, 3, 400)],
)
def test_matches_torch_binning_bit_for_bit(C, N, W, H, seed, max_radius_px):
    means2d, radii, depths, tw, th = footprints(C, N, W, H, seed, max_radius_px)
    ours = isect_tiles_cpu(means2d, radii, depths, TILE_SIZE, tw, th)
    twin = torch_binning(means2d, radii, depths, tw, th)
    assert twin[1].numel() > 0
    for name, a, b in zip(("tiles_per_gauss", "isect_ids", "flatten_ids", "isect_offsets"), ours, twin):
        assert a.dtype == b.dtype and torch.equal(a, b), name


def test_no_intersections():
    means2d, radii, depths, tw, th = footprints(2, 40, 64, 48, 4)
    tiles_per_gauss, isect_ids, flatten_ids, offsets = isect_tiles_cpu(
        means2d, torch.zeros_like(radii), depths, TILE_SIZE, tw, th
    )
    assert tiles_per_gauss.sum() == 0 and isect_ids.numel() == 0 and flatten_ids.numel() == 0
    assert offsets.shape == (2, th, tw) and (offsets == 0).all()


def test_too_many_cameras_for_the_key_is_a_clear_error():
    means2d, radii, depths, *_ = footprints(1, 10, 64, 48, 5)
    with pytest.raises(ValueError, match="cameras"):
        isect_tiles_cpu(means2d, radii, depths, TILE_SIZE, 2**16, 2**16)
