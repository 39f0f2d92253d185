"""SH colours, camera batches, render modes and rendered normals."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.render import rasterize
from lhgs.render.colour.sh import sh_to_rgb
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat

W, H = 40, 30


def _cameras(C=3):
    views = [viewmat(0.0), viewmat(0.2, (0.1, 0.0, 0.2)), viewmat(-0.3, (-0.1, 0.05, 0.0))][:C]
    return torch.stack(views), pinhole_Ks(C, W, H, 40.0)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_sh_colours_match_gsplat_reference(degree):
    torch_impl = pytest.importorskip("gsplat.cuda._torch_impl",
                                     reason="gsplat (pure-PyTorch reference) is not importable")
    g = torch.Generator().manual_seed(degree)
    means, coeffs = torch.randn(50, 3, generator=g), torch.randn(2, 50, 16, 3, generator=g)
    centres = torch.randn(2, 3, generator=g)
    ours = sh_to_rgb(degree, coeffs, means, centres)
    dirs = means[None] - centres[:, None]
    ref = torch.clamp_min(torch_impl._spherical_harmonics(degree, dirs, coeffs) + 0.5, 0.0)
    torch.testing.assert_close(ours, ref, rtol=1e-5, atol=1e-6)


def test_degree_zero_sh_is_the_dc_colour():
    scene = random_scene(30, seed=1)
    viewmats, Ks = _cameras()
    sh = torch.zeros(30, 4, 3)
    sh[:, 0] = (scene.colors - 0.5) / 0.28209479177387814
    sh[:, 1:] = torch.randn(30, 3, 3)  # ignored at degree 0
    args = (scene.means, scene.quats, scene.scales, scene.opacities)
    from_sh, _, _ = rasterize(*args, sh, viewmats, Ks, W, H, sh_degree=0, backend="torch")
    plain, _, _ = rasterize(*args, scene.colors, viewmats, Ks, W, H, backend="torch")
    torch.testing.assert_close(from_sh, plain, atol=1e-5, rtol=1e-5)


def test_a_camera_batch_equals_cameras_rendered_one_by_one():
    scene = random_scene(150, seed=2)
    viewmats, Ks = _cameras()
    args = (scene.means, scene.quats, scene.scales, scene.opacities, scene.colors)
    bg = torch.rand(3, 3)
    batch, alphas, meta = rasterize(*args, viewmats, Ks, W, H, backgrounds=bg, render_mode="RGB+D", backend="torch")
    assert batch.shape == (3, H, W, 4) and meta["means2d"].shape == (3, 150, 2) and meta["n_cameras"] == 3
    for c in range(3):
        single, single_alpha, _ = rasterize(*args, viewmats[c:c + 1], Ks[c:c + 1], W, H, backgrounds=bg[c:c + 1],
                                            render_mode="RGB+D", backend="torch")
        torch.testing.assert_close(batch[c:c + 1], single)
        torch.testing.assert_close(alphas[c:c + 1], single_alpha)


def test_render_modes_share_one_composite():
    scene = random_scene(150, seed=3)
    viewmats, Ks = _cameras(2)
    args = (scene.means, scene.quats, scene.scales, scene.opacities, torch.rand(2, 150, 5), viewmats, Ks, W, H)
    out = {mode: rasterize(*args, render_mode=mode, backend="torch") for mode in ("RGB", "D", "ED", "RGB+D", "RGB+ED")}
    alphas = out["RGB"][1]
    assert out["RGB"][0].shape == (2, H, W, 5) and out["D"][0].shape == (2, H, W, 1)
    assert out["RGB+D"][0].shape == (2, H, W, 6) and out["RGB+ED"][0].shape == (2, H, W, 6)
    torch.testing.assert_close(out["RGB+D"][0][..., :5], out["RGB"][0])
    torch.testing.assert_close(out["RGB+D"][0][..., 5:], out["D"][0])
    torch.testing.assert_close(out["ED"][0], out["D"][0] / alphas.clamp(min=1e-10))
    torch.testing.assert_close(out["RGB+ED"][0][..., 5:], out["ED"][0])
    covered = alphas[..., 0] > 0.5
    depth = out["ED"][0][..., 0][covered]
    assert covered.any() and (depth > 2.0 - 1e-4).all() and (depth < 5.0 + 1e-4).all()  # the scene's z range


def _flat_disc(normal_axis_quat, flip_sign=1.0):
    means = torch.tensor([[0.0, 0.0, 2.0]])
    scales = torch.tensor([[0.3, 0.3, 1e-3]])
    return means, normal_axis_quat * flip_sign, scales, torch.tensor([0.9]), torch.ones(1, 3)


@pytest.mark.parametrize("quat", [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # normal +z, and flipped to -z
def test_normal_of_a_facing_disc_points_at_the_camera(quat):
    g = _flat_disc(torch.tensor([quat]))
    _, alphas, meta = rasterize(*g, viewmat()[None], pinhole_Ks(1, W, H, 40.0), W, H, render_normals=True,
                                backend="torch")
    normals = meta["normals"]
    assert normals.shape == (1, H, W, 3)
    covered = alphas[..., 0] > 0
    torch.testing.assert_close(normals[covered], torch.tensor([0.0, 0.0, -1.0]).expand(int(covered.sum()), 3))
    assert (normals[~covered] == 0).all()


def test_normals_are_rotated_into_the_camera_frame():
    tilt = 0.4  # disc rotated about y by 0.4 rad; camera yawed the same way sees it face-on
    quat = torch.tensor([[math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0]])
    g = _flat_disc(quat)
    view = viewmat(-tilt, (0.0, 0.0, 0.0))
    view[:3, 3] = -view[:3, :3] @ torch.tensor([2.0 * math.sin(tilt), 0.0, 2.0 - 2.0 * math.cos(tilt)])
    _, alphas, meta = rasterize(*g, view[None], pinhole_Ks(1, W, H, 40.0), W, H, render_normals=True, backend="torch")
    covered = alphas[..., 0] > 0.01
    expected = view[:3, :3] @ -torch.tensor([math.sin(tilt), 0.0, math.cos(tilt)])
    torch.testing.assert_close(meta["normals"][covered], expected.expand(int(covered.sum()), 3), atol=1e-5, rtol=0)
