"""Tile binning against gsplat's pure-PyTorch reference, and its invariants."""

from __future__ import annotations

import pytest
import torch

from lhgs.render.tiles import TILE_SIZE, isect_offset_encode, isect_tiles, tile_grid

torch_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat (pure-PyTorch reference) is not importable")


def _footprints(C=2, N=80, W=70, H=50, seed=0):
    g = torch.Generator().manual_seed(seed)
    means2d = torch.rand(C, N, 2, generator=g) * torch.tensor([W + 40.0, H + 40.0]) - 20.0
    radii = torch.randint(0, 25, (C, N, 2), generator=g).to(torch.int32)
    radii[0, :6] = 0  # culled
    radii[1, :3, 0] = 0  # half-culled counts as culled
    depths = torch.rand(C, N, generator=g) * 5 + 0.1
    depths[0, 10] = depths[0, 11]  # a tie: broken by the flattened index
    return means2d, radii, depths, *tile_grid(W, H)


def test_isect_tiles_match_gsplat_reference():
    means2d, radii, depths, tw, th = _footprints()
    ours = isect_tiles(means2d, radii, depths, TILE_SIZE, tw, th)
    ref = torch_impl._isect_tiles(means2d, radii, depths, TILE_SIZE, tw, th)
    for name, a, b in zip(("tiles_per_gauss", "isect_ids", "flatten_ids"), ours, ref):
        assert a.dtype == b.dtype, name
        assert torch.equal(a, b), name
    offsets = isect_offset_encode(ours[1], 2, tw, th)
    assert torch.equal(offsets, torch_impl._isect_offset_encode(ref[1], 2, tw, th))


def test_offsets_delimit_each_tile_in_depth_order():
    means2d, radii, depths, tw, th = _footprints(seed=1)
    _, isect_ids, flatten_ids = isect_tiles(means2d, radii, depths, TILE_SIZE, tw, th)
    offsets = isect_offset_encode(isect_ids, 2, tw, th).reshape(-1).tolist() + [isect_ids.numel()]
    for slot in range(2 * tw * th):
        ids = flatten_ids[offsets[slot]: offsets[slot + 1]].long()
        camera, tile = divmod(slot, tw * th)
        assert (ids // 80 == camera).all()
        d = depths.reshape(-1)[ids]
        assert (d[1:] >= d[:-1]).all()
        # every listed Gaussian's rectangle really covers this tile
        x, y = tile % tw, tile // tw
        m, r = means2d.reshape(-1, 2)[ids], radii.reshape(-1, 2)[ids].float()
        assert ((m[:, 0] + r[:, 0]) > x * TILE_SIZE).all() and ((m[:, 0] - r[:, 0]) < (x + 1) * TILE_SIZE).all()
        assert ((m[:, 1] + r[:, 1]) > y * TILE_SIZE).all() and ((m[:, 1] - r[:, 1]) < (y + 1) * TILE_SIZE).all()


def test_no_intersections_give_zero_offsets():
    means2d, radii, depths, tw, th = _footprints()
    tiles_per_gauss, isect_ids, flatten_ids = isect_tiles(means2d, torch.zeros_like(radii), depths, TILE_SIZE, tw, th)
    assert tiles_per_gauss.sum() == 0 and isect_ids.numel() == 0 and flatten_ids.numel() == 0
    assert (isect_offset_encode(isect_ids, 2, tw, th) == 0).all()
