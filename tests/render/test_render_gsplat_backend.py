"""The gsplat CUDA pass-through against the torch twin (needs CUDA and gsplat's kernels)."""

from __future__ import annotations

import pytest
import torch

from lhgs.render import rasterize
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat

pytestmark = pytest.mark.cuda
if not torch.cuda.is_available():
    pytest.skip("the gsplat backend needs a CUDA device", allow_module_level=True)
pytest.importorskip("gsplat", reason="the gsplat backend needs the gsplat package")

W, H = 64, 48


def _inputs(device):
    scene = random_scene(300, seed=11)
    viewmats = torch.stack([viewmat(), viewmat(0.2, (0.1, 0.0, 0.2))])
    tensors = (scene.means, scene.quats, scene.scales, scene.opacities, torch.randn(300, 4, 3) * 0.3,
               viewmats, pinhole_Ks(2, W, H, 50.0), torch.rand(2, 3))
    return [t.to(device) for t in tensors]


def _render(backend, camera_model, device):
    means, quats, scales, opacities, sh, viewmats, Ks, bg = _inputs(device)
    leaves = [t.requires_grad_(True) for t in (means, quats, scales, opacities, sh)]
    width, height = (W, H) if camera_model == "pinhole" else (2 * H, H)
    image, alphas, meta = rasterize(
        *leaves, viewmats, Ks, width, height, sh_degree=1, backgrounds=bg, render_mode="RGB+ED",
        camera_model=camera_model, backend=backend, render_normals=True,
    )
    (image.sum() + meta["normals"].sum()).backward()
    return [image, alphas, meta["normals"]] + [t.grad for t in leaves]


@pytest.mark.parametrize("camera_model", ["pinhole", "equirect"])
def test_gsplat_backend_matches_the_torch_twin(camera_model):
    ours = _render("torch", camera_model, "cuda")
    theirs = _render("gsplat", camera_model, "cuda")
    for name, a, b in zip(("image", "alphas", "normals"), ours[:3], theirs[:3]):
        torch.testing.assert_close(b, a, atol=1e-4, rtol=1e-4, msg=name)
    for name, a, b in zip(("means", "quats", "scales", "opacities", "sh"), ours[3:], theirs[3:]):
        scale = a.abs().max().clamp_min(1.0)
        torch.testing.assert_close(b / scale, a / scale, atol=1e-4, rtol=1e-3, msg=f"d/d{name}")
