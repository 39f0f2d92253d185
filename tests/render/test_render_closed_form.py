"""Renders with known answers: an isotropic footprint, an opaque layer's depth, panorama geometry."""

from __future__ import annotations

import math

import torch

from lhgs.render import rasterize
from tests.fixtures.render_scenes import pinhole_Ks, viewmat

W, H, FOCAL = 48, 40, 60.0


def _one_gaussian(mean, scale, opacity=0.8, dtype=torch.float32):
    return (
        torch.tensor([mean], dtype=dtype), torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=dtype),
        torch.tensor([scale], dtype=dtype), torch.tensor([opacity], dtype=dtype), torch.ones(1, 3, dtype=dtype),
    )


def test_isotropic_gaussian_renders_its_analytic_footprint():
    sigma_m, z_m, opacity = 0.05, 2.0, 0.8
    g = _one_gaussian([0.0, 0.0, z_m], [sigma_m] * 3, opacity)
    _, alphas, meta = rasterize(*g, viewmat()[None], pinhole_Ks(1, W, H, FOCAL), W, H, backend="torch")
    s2 = (FOCAL * sigma_m / z_m) ** 2 + 0.3
    y, x = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    expected = opacity * torch.exp(-((x - W / 2) ** 2 + (y - H / 2) ** 2) / (2 * s2))
    expected = torch.where(expected >= 1 / 255, expected, torch.zeros_like(expected))
    torch.testing.assert_close(alphas[0, ..., 0], expected, atol=1e-6, rtol=1e-5)
    assert expected.count_nonzero() > 50


def test_fronto_parallel_opaque_layer_renders_its_exact_depth():
    depth_m, spacing_m = 3.0, 0.05
    xs = torch.arange(-30, 31) * spacing_m  # covers the whole view at 3 m
    gx, gy = torch.meshgrid(xs, xs, indexing="ij")
    n = gx.numel()
    means = torch.stack([gx.flatten(), gy.flatten(), torch.full((n,), depth_m)], dim=-1)
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1)
    scales = torch.tensor([[spacing_m, spacing_m, 1e-4]]).repeat(n, 1)
    image, alphas, _ = rasterize(
        means, quats, scales, torch.full((n,), 0.99), torch.rand(n, 3), viewmat()[None],
        pinhole_Ks(1, W, H, FOCAL), W, H, render_mode="RGB+ED", backend="torch",
    )
    assert (alphas > 0.999).all()
    torch.testing.assert_close(image[..., 3], torch.full((1, H, W), depth_m), atol=1e-5, rtol=0)
    accumulated, _, _ = rasterize(
        means, quats, scales, torch.full((n,), 0.99), torch.rand(n, 3), viewmat()[None],
        pinhole_Ks(1, W, H, FOCAL), W, H, render_mode="D", backend="torch",
    )
    torch.testing.assert_close(accumulated[..., 0], depth_m * alphas[..., 0], atol=1e-5, rtol=0)


def _equirect(g, width=64, view=None, **kw):
    view = viewmat()[None] if view is None else view
    return rasterize(*g, view, pinhole_Ks(1, 1, 1, 1.0), width, width // 2, camera_model="equirect", backend="torch",
                     **kw)


def test_equirect_gaussian_lands_where_longitude_and_latitude_say():
    width = 64
    for lon, lat in ((0.0, 0.0), (0.7, 0.3), (-2.0, -0.6), (2.9, 1.1)):
        r = 2.0
        mean = [r * math.cos(lat) * math.sin(lon), r * math.sin(lat), r * math.cos(lat) * math.cos(lon)]
        _, alphas, meta = _equirect(_one_gaussian(mean, [0.02] * 3), width)
        u = width * (lon / (2 * math.pi) + 0.5)
        v = (width // 2) * (lat / math.pi + 0.5)
        torch.testing.assert_close(meta["means2d"][0, 0], torch.tensor([u, v]), atol=1e-4, rtol=0)
        torch.testing.assert_close(meta["depths"][0, 0], torch.tensor(r))
        peak = divmod(int(alphas[0, ..., 0].argmax()), width)
        assert abs(peak[0] + 0.5 - v) <= 1.0 and abs(peak[1] + 0.5 - u) <= 1.0


def test_equirect_straight_ahead_is_the_image_centre():
    _, alphas, meta = _equirect(_one_gaussian([0.0, 0.0, 2.0], [0.03] * 3), 64)
    torch.testing.assert_close(meta["means2d"][0, 0], torch.tensor([32.0, 16.0]))
    centre = alphas[0, 15:17, 31:33, 0]
    assert torch.allclose(centre, centre.max().expand_as(centre)) and centre.max() == alphas.max()


def test_equirect_seam_gaussian_renders_on_both_sides_as_a_rotated_copy():
    """A Gaussian on the seam equals the same Gaussian straight ahead, rolled by half the width."""
    width = 64
    gauss_behind = _one_gaussian([0.1, 0.2, -2.0], [0.15, 0.1, 0.2])
    gauss_ahead = _one_gaussian([-0.1, 0.2, 2.0], [0.15, 0.1, 0.2])  # rotated by pi about y
    img_b, alpha_b, meta = _equirect(gauss_behind, width)
    img_a, alpha_a, _ = _equirect(gauss_ahead, width)
    assert alpha_b[0, :, 0].max() > 0.05 and alpha_b[0, :, -1].max() > 0.05
    torch.testing.assert_close(alpha_b, torch.roll(alpha_a, width // 2, dims=2), atol=2e-5, rtol=0)
    assert meta["tiles_per_gauss"].shape == (1, 1) and meta["tiles_per_gauss"][0, 0] >= 2


def test_equirect_seam_gradients_sum_back_per_gaussian():
    width = 64
    leaves = [t.requires_grad_(True) for t in _one_gaussian([0.1, 0.2, -2.0], [0.15, 0.1, 0.2])]
    rolled = [t.detach().clone().requires_grad_(True) for t in _one_gaussian([-0.1, 0.2, 2.0], [0.15, 0.1, 0.2])]
    weights = torch.rand(1, width // 2, width, 3)
    image, _, meta = _equirect(leaves, width, absgrad=True)
    (image * weights).sum().backward()
    image_r, _, meta_r = _equirect(rolled, width, absgrad=True)
    (image_r * torch.roll(weights, -(width // 2), dims=2)).sum().backward()
    torch.testing.assert_close(leaves[3].grad, rolled[3].grad, atol=1e-4, rtol=1e-3)  # opacity
    torch.testing.assert_close(meta["means2d"].grad, meta_r["means2d"].grad, atol=1e-4, rtol=1e-3)
    torch.testing.assert_close(meta["means2d"].absgrad, meta_r["means2d"].absgrad, atol=1e-4, rtol=1e-3)
