"""End to end through ``lhgs.render.rasterize``: backend "cpu" against backend "torch" (the twin).

Backend "cpu" runs the compiled raster kernel and tile binning, and for pinhole cameras
the compiled projection too; backend "torch" runs their torch twins. Gradients flow back
to the 3D parameters and the camera poses.
"""

from __future__ import annotations

import pytest
import torch

from lhgs.render.api import rasterize
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat
from tests.render.test_render_cpu import assert_relative


def panorama_scene(N: int, seed: int):
    """Gaussians all around the origin, 2 to 5 m away, for an equirect camera there."""
    scene = random_scene(N, seed=seed)
    g = torch.Generator().manual_seed(seed + 100)
    direction = torch.nn.functional.normalize(torch.randn(N, 3, generator=g), dim=-1)
    scene.means = direction * (2.0 + 3.0 * torch.rand(N, 1, generator=g))
    return scene


def render(backend: str, camera_model: str, sh_degree: int | None, render_mode: str, C: int, seed: int = 0):
    width, height = (64, 32) if camera_model == "equirect" else (56, 40)
    scene = panorama_scene(120, seed) if camera_model == "equirect" else random_scene(150, seed=seed)
    means, quats, scales, opacities, rgb = scene.leaves()
    g = torch.Generator().manual_seed(seed + 1)
    colors = rgb
    if sh_degree is not None:
        colors = (0.3 * torch.randn(150 if camera_model == "pinhole" else 120, (sh_degree + 1) ** 2, 3, generator=g))
        colors = colors.requires_grad_(True)
    viewmats = torch.stack([viewmat(0.15 * i, (0.05 * i, -0.02 * i, 0.1 * i)) for i in range(C)]).requires_grad_(True)
    n_color = 3
    backgrounds = torch.rand(C, n_color, generator=g) if render_mode.startswith("RGB") else None
    image, alphas, meta = rasterize(
        means, quats, scales, opacities, colors, viewmats, pinhole_Ks(C, width, height, 50.0), width, height,
        sh_degree=sh_degree, backgrounds=backgrounds, render_mode=render_mode, camera_model=camera_model,
        backend=backend, render_normals=True, absgrad=True,
    )
    normals = meta["normals"]
    h = torch.Generator().manual_seed(seed + 2)
    loss = sum((t * torch.randn(t.shape, generator=h)).sum() for t in (image, alphas, normals))
    loss.backward()
    leaves = {"means": means, "quats": quats, "scales": scales, "opacities": opacities, "colors": colors,
              "viewmats": viewmats}
    grads = {k: torch.zeros_like(v) if v.grad is None else v.grad for k, v in leaves.items()}
    # "ED" divides by alpha, which magnifies float32 rounding near the silhouette (alpha ~ 1e-2):
    # compare the composited value, image * alpha, which is what the raster kernel produces.
    composited = image * alphas if render_mode.endswith("ED") else image
    outputs = {"image": composited.detach(), "alphas": alphas.detach(), "normals": normals.detach()}
    return outputs, grads, meta["means2d"].absgrad


@pytest.mark.parametrize(
    "camera_model, sh_degree, render_mode, C",
    [
        ("pinhole", None, "RGB+ED", 2),
        ("pinhole", 0, "RGB", 1),
        ("pinhole", 1, "RGB+D", 2),
        ("pinhole", 2, "D", 1),
        ("pinhole", 3, "RGB+ED", 3),
        ("equirect", None, "RGB+D", 1),
        ("equirect", 3, "ED", 2),
    ],
)
def test_cpu_backend_matches_torch_backend(camera_model, sh_degree, render_mode, C):
    ours, ours_grads, ours_abs = render("cpu", camera_model, sh_degree, render_mode, C)
    twin, twin_grads, twin_abs = render("torch", camera_model, sh_degree, render_mode, C)
    assert float(twin["alphas"].max()) > 0.5  # the views see the splats
    for name in ours:
        torch.testing.assert_close(ours[name], twin[name], rtol=0, atol=1e-5,
                                   msg=lambda m: f"{name}: {m}")  # noqa: B023
    for name in ours_grads:
        assert_relative(ours_grads[name], twin_grads[name], what=f"d/d{name}")
    assert_relative(ours_abs, twin_abs, what="absgrad")
