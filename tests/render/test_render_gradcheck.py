"""float64 gradcheck of the torch twin end to end: projection + binning + raster."""

from __future__ import annotations

import torch

from lhgs.render import rasterize
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat

W, H = 12, 10


def test_gradcheck_through_projection_and_raster_including_viewmats():
    scene = random_scene(4, depth_m=(2.0, 3.0), spread_m=0.3, scale_m=(0.1, 0.2), seed=5, dtype=torch.float64)
    viewmats = torch.stack([viewmat(0.05, (0.02, 0.0, 0.1)), viewmat(-0.1, (-0.05, 0.03, 0.0))]).double()
    Ks = pinhole_Ks(2, W, H, 14.0, dtype=torch.float64)
    backgrounds = torch.tensor([[0.2, 0.3, 0.4], [0.9, 0.1, 0.5]], dtype=torch.float64)
    inputs = [t.requires_grad_(True) for t in (*scene.leaves(), viewmats.clone(), backgrounds)]

    def render(means, quats, scales, opacities, colors, viewmats, backgrounds):
        image, alphas, meta = rasterize(
            means, quats, scales, opacities, colors, viewmats, Ks, W, H, backgrounds=backgrounds,
            render_mode="RGB+ED", backend="torch", render_normals=True,
        )
        return image, alphas, meta["normals"]

    assert torch.autograd.gradcheck(render, inputs, eps=1e-6, atol=1e-5, rtol=1e-3, fast_mode=True)


def test_gradcheck_equirect_across_the_seam():
    scene = random_scene(3, scale_m=(0.2, 0.3), seed=6, dtype=torch.float64)
    scene.means[:] = torch.tensor([[0.05, 0.1, -2.0], [1.5, -0.2, 0.5], [-0.3, 0.4, 1.8]], dtype=torch.float64)
    inputs = [t.requires_grad_(True) for t in (*scene.leaves(), viewmat(0.02).double()[None].clone())]
    Ks = pinhole_Ks(1, 32, 16, 10.0, dtype=torch.float64)

    def render(means, quats, scales, opacities, colors, viewmats):
        image, alphas, _ = rasterize(
            means, quats, scales, opacities, colors, viewmats, Ks, 32, 16,
            render_mode="RGB+D", camera_model="equirect", backend="torch",
        )
        return image, alphas

    assert torch.autograd.gradcheck(render, inputs, eps=1e-6, atol=1e-5, rtol=1e-3, fast_mode=True)
