"""Projected (2D) Gaussian scenes for raster-level tests: means2d, conics, features, binning."""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import Tensor

from lhgs.render.tiles import TILE_SIZE, isect_offset_encode, isect_tiles, tile_grid


@dataclass
class RasterScene:
    means2d: Tensor  # [C, N, 2] pixels
    conics: Tensor  # [C, N, 3]
    colors: Tensor  # [C, N, D]
    opacities: Tensor  # [C, N]
    backgrounds: Tensor | None  # [C, D]
    width: int
    height: int
    tile_size: int
    isect_offsets: Tensor  # [C, TH, TW] int32
    flatten_ids: Tensor  # [M] int32

    def leaves(self) -> list[Tensor]:
        """Fresh leaf copies (requires_grad) of the differentiable inputs, background last."""
        tensors = [self.means2d, self.conics, self.colors, self.opacities]
        if self.backgrounds is not None:
            tensors.append(self.backgrounds)
        return [t.detach().clone().requires_grad_(True) for t in tensors]

    def call(self, raster_fn, leaves: list[Tensor], absgrad: bool = False) -> tuple[Tensor, Tensor]:
        """Rasterize with ``raster_fn`` (a function of the twin's signature) on ``leaves``."""
        means2d, conics, colors, opacities = leaves[:4]
        backgrounds = leaves[4] if len(leaves) > 4 else None
        return raster_fn(
            means2d, conics, colors, opacities, self.width, self.height, self.tile_size,
            self.isect_offsets, self.flatten_ids, backgrounds, absgrad=absgrad,
        )


def covariance_to_conic(cov: Tensor) -> Tensor:
    """[..., 2, 2] covariance (pixels^2) -> [..., 3] conic (a, b, c) of its inverse."""
    a, b, c = cov[..., 0, 0], cov[..., 0, 1], cov[..., 1, 1]
    det = a * c - b * b
    return torch.stack([c / det, -b / det, a / det], dim=-1)


def bin_scene(scene: RasterScene, radii: Tensor, depths: Tensor) -> RasterScene:
    """``scene`` with its tile lists rebuilt from footprints ``radii`` [C, N, 2] and ``depths`` [C, N]."""
    C = depths.shape[0]
    tile_width, tile_height = tile_grid(scene.width, scene.height, scene.tile_size)
    _, isect_ids, flatten_ids = isect_tiles(scene.means2d, radii, depths, scene.tile_size, tile_width, tile_height)
    offsets = isect_offset_encode(isect_ids, C, tile_width, tile_height)
    return replace(scene, isect_offsets=offsets, flatten_ids=flatten_ids)


def random_scene(
    C: int = 2,
    N: int = 200,
    D: int = 3,
    width: int = 50,
    height: int = 37,
    sigma_px: tuple[float, float] = (0.5, 6.0),
    opacity: tuple[float, float] = (0.05, 0.95),
    with_background: bool = True,
    tile_size: int = TILE_SIZE,
    seed: int = 0,
) -> RasterScene:
    """Anisotropic Gaussians with standard deviations in ``sigma_px``, binned at 3 sigma.

    Means spill a little outside the image so that edge tiles and cropping are exercised.
    """
    g = torch.Generator().manual_seed(seed)
    lo, hi = sigma_px
    size = torch.tensor([width, height], dtype=torch.float32)
    means2d = torch.rand(C, N, 2, generator=g) * (size * 1.2) - 0.1 * size
    std = lo + (hi - lo) * torch.rand(C, N, 2, generator=g)
    angle = torch.rand(C, N, generator=g) * torch.pi
    rot = torch.stack([torch.cos(angle), -torch.sin(angle), torch.sin(angle), torch.cos(angle)], -1).reshape(C, N, 2, 2)
    cov = rot @ torch.diag_embed(std**2) @ rot.transpose(-1, -2)
    opac = opacity[0] + (opacity[1] - opacity[0]) * torch.rand(C, N, generator=g)
    scene = RasterScene(
        means2d=means2d,
        conics=covariance_to_conic(cov),
        colors=torch.rand(C, N, D, generator=g),
        opacities=opac,
        backgrounds=torch.rand(C, D, generator=g) if with_background else None,
        width=width, height=height, tile_size=tile_size,
        isect_offsets=torch.empty(0), flatten_ids=torch.empty(0),
    )
    radii = torch.ceil(3.0 * torch.sqrt(torch.diagonal(cov, dim1=-2, dim2=-1))).to(torch.int32)
    return bin_scene(scene, radii, 1.0 + torch.rand(C, N, generator=g))
