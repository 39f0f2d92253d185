"""The pure-PyTorch raster twin against a per-pixel sequential transcription of gsplat's kernel."""

from __future__ import annotations

import math

import torch

from lhgs.render.raster_torch import rasterize_to_pixels_torch
from tests.fixtures.raster_scenes import random_scene


def _sequential_reference(scene):
    """gsplat 1.5.3's forward loop, pixel by pixel, in Python floats (float64)."""
    C, N, D = scene.colors.shape
    _, th, tw = scene.isect_offsets.shape
    offsets = scene.isect_offsets.reshape(-1).tolist() + [scene.flatten_ids.numel()]
    out = torch.zeros(C, scene.height, scene.width, D, dtype=torch.float64)
    alphas = torch.zeros(C, scene.height, scene.width, 1, dtype=torch.float64)
    m, con, col, op = (t.reshape(C * N, -1).double()
                       for t in (scene.means2d, scene.conics, scene.colors, scene.opacities))
    for c in range(C):
        for y in range(scene.height):
            for x in range(scene.width):
                slot = c * tw * th + (y // scene.tile_size) * tw + x // scene.tile_size
                T, acc = 1.0, torch.zeros(D, dtype=torch.float64)
                for g in scene.flatten_ids[offsets[slot]: offsets[slot + 1]].tolist():
                    dx, dy = m[g, 0].item() - (x + 0.5), m[g, 1].item() - (y + 0.5)
                    a, b, cc = con[g].tolist()
                    sigma = 0.5 * (a * dx * dx + cc * dy * dy) + b * dx * dy
                    alpha = min(0.999, op[g, 0].item() * math.exp(-sigma))
                    if sigma < 0 or alpha < 1 / 255:
                        continue
                    next_T = T * (1 - alpha)
                    if next_T <= 1e-4:
                        break
                    acc += alpha * T * col[g]
                    T = next_T
                bg = scene.backgrounds[c].double() if scene.backgrounds is not None else 0.0
                out[c, y, x] = acc + T * bg
                alphas[c, y, x] = 1 - T
    return out, alphas


def test_matches_sequential_kernel_with_partial_tiles_and_background():
    scene = random_scene(C=2, N=120, D=4, width=37, height=21, opacity=(0.3, 0.99))
    colors, alphas = scene.call(rasterize_to_pixels_torch, scene.leaves()[:4] + [scene.backgrounds])
    ref_colors, ref_alphas = _sequential_reference(scene)
    assert colors.shape == (2, 21, 37, 4) and alphas.shape == (2, 21, 37, 1)
    torch.testing.assert_close(colors.double(), ref_colors, atol=2e-6, rtol=0)
    torch.testing.assert_close(alphas.double(), ref_alphas, atol=2e-6, rtol=0)
    assert (ref_alphas > 0.99).any(), "scene should saturate some pixels so the T <= 1e-4 stop is exercised"


def test_no_gaussians_render_the_background():
    scene = random_scene(C=2, N=0, width=20, height=18)
    colors, alphas = scene.call(rasterize_to_pixels_torch, scene.leaves())
    assert (alphas == 0).all()
    torch.testing.assert_close(colors, scene.backgrounds[:, None, None, :].expand_as(colors))


def test_absgrad_is_the_sum_over_pixels_of_absolute_gradients():
    scene = random_scene(C=1, N=6, D=2, width=10, height=9, sigma_px=(1.0, 3.0), seed=3)
    weights = torch.randn(1, 9, 10, 2, generator=torch.Generator().manual_seed(0))
    leaves = scene.leaves()
    colors, _ = scene.call(rasterize_to_pixels_torch, leaves, absgrad=True)
    (colors * weights).sum().backward()
    reference = torch.zeros(1, 6, 2)
    for y in range(9):
        for x in range(10):
            pixel_leaves = scene.leaves()
            pixel_colors, _ = scene.call(rasterize_to_pixels_torch, pixel_leaves)
            (pixel_colors[0, y, x] * weights[0, y, x]).sum().backward()
            reference += pixel_leaves[0].grad.abs()
    torch.testing.assert_close(leaves[0].absgrad, reference, atol=1e-6, rtol=1e-5)
    assert (leaves[0].absgrad > leaves[0].grad.abs() + 1e-6).any(), "signs should cancel somewhere"
