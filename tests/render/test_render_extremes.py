"""Stiff inputs with defined outcomes, and rejection of bad inputs with the tensor named."""

from __future__ import annotations

import pytest
import torch

from lhgs.render import rasterize
from lhgs.render.validation import RenderInputError
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat

W, H = 32, 24


def _render_and_backward(scene_tensors, camera_model="pinhole"):
    leaves = [t.detach().clone().requires_grad_(True) for t in scene_tensors]
    view = viewmat(0.1, (0.05, 0.0, 0.0))[None].requires_grad_(True)
    width, height = (W, H) if camera_model == "pinhole" else (2 * H, H)
    image, alphas, meta = rasterize(
        *leaves, view, pinhole_Ks(1, width, height, 30.0), width, height, render_mode="RGB+ED",
        camera_model=camera_model, backend="torch", render_normals=True,
        backgrounds=torch.ones(1, 3, requires_grad=True),
    )
    (image.sum() + alphas.sum() + meta["normals"].sum()).backward()
    return image, alphas, meta, leaves + [view]


def _stiff(kind: str) -> list[torch.Tensor]:
    s = random_scene(20, depth_m=(1.0, 3.0), spread_m=0.5, seed=7)
    logits = None
    if kind == "ratio_1e-6":
        s.scales[:, 2] = s.scales[:, 0] * 1e-6
    elif kind == "scale_1e-8":
        s.scales[:] = 1e-8
    elif kind == "scale_1e3":
        s.scales[:] = 1e3
    elif kind == "camera_inside":
        s.means[:3] = torch.tensor([0.0, 0.0, 0.3])
        s.scales[:3] = 2.0
    elif kind == "opacity_logits_50":
        logits = torch.where(torch.arange(20) % 2 == 0, 50.0, -50.0)
    opacities = torch.sigmoid(logits) if logits is not None else s.opacities
    return [s.means, s.quats, s.scales, opacities, s.colors]


@pytest.mark.parametrize("camera_model", ["pinhole", "equirect"])
@pytest.mark.parametrize("kind", ["ratio_1e-6", "scale_1e-8", "scale_1e3", "camera_inside", "opacity_logits_50"])
def test_stiff_scenes_give_finite_outputs_and_gradients(kind, camera_model):
    image, alphas, meta, leaves = _render_and_backward(_stiff(kind), camera_model)
    assert torch.isfinite(image).all() and torch.isfinite(alphas).all() and torch.isfinite(meta["normals"]).all()
    for t in leaves:
        assert t.grad is not None and torch.isfinite(t.grad).all()
    assert torch.isfinite(meta["means2d"].grad).all()
    if kind == "scale_1e3":
        assert (alphas > 0.99).all()  # huge splats cover every pixel


@pytest.mark.parametrize("z_m", [-2.0, 0.005])
def test_behind_camera_and_inside_near_plane_render_only_background(z_m):
    s = random_scene(5)
    s.means[:, 2] = z_m
    image, alphas, meta, leaves = _render_and_backward([s.means, s.quats, s.scales, s.opacities, s.colors])
    assert (meta["radii"] == 0).all() and (alphas == 0).all()
    torch.testing.assert_close(image[..., :3], torch.ones(1, H, W, 3))
    assert all(t.grad is None or (t.grad == 0).all() for t in leaves)


def test_no_gaussians_render_the_background():
    bg = torch.tensor([[0.1, 0.5, 0.9]])
    empty = torch.zeros(0, 3)
    image, alphas, meta = rasterize(
        empty, torch.zeros(0, 4), empty, torch.zeros(0), empty, viewmat()[None], pinhole_Ks(1, W, H, 30.0),
        W, H, backgrounds=bg, backend="torch",
    )
    assert image.shape == (1, H, W, 3) and (alphas == 0).all()
    torch.testing.assert_close(image, bg[:, None, None, :].expand(1, H, W, 3))


def _valid_args():
    s = random_scene(4)
    return dict(means=s.means, quats=s.quats, scales=s.scales, opacities=s.opacities, colors=s.colors,
                viewmats=viewmat()[None], Ks=pinhole_Ks(1, W, H, 30.0), width=W, height=H)


@pytest.mark.parametrize("name", ["means", "quats", "scales", "opacities", "colors", "viewmats", "Ks"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_inputs_are_rejected_naming_the_tensor(name, bad):
    args = _valid_args()
    args[name] = args[name].clone()
    args[name].view(-1)[0] = bad
    with pytest.raises(RenderInputError, match=rf"^rasterize: {name}: contains {'NaN' if bad != bad else 'Inf'}"):
        rasterize(**args, backend="torch")


def test_bad_shapes_and_options_are_named():
    args = _valid_args()
    with pytest.raises(RenderInputError, match="quats: shape"):
        rasterize(**{**args, "quats": torch.ones(4, 3)}, backend="torch")
    with pytest.raises(RenderInputError, match="Ks: shape"):
        rasterize(**{**args, "Ks": torch.ones(2, 3, 3)}, backend="torch")
    with pytest.raises(RenderInputError, match="backgrounds: shape"):
        rasterize(**args, backgrounds=torch.ones(1, 4), backend="torch")
    with pytest.raises(RenderInputError, match="colors: 1 SH coefficients, sh_degree = 1 needs 4"):
        rasterize(**{**args, "colors": torch.ones(4, 1, 3)}, sh_degree=1, backend="torch")
    with pytest.raises(RenderInputError, match="render_mode: 'RGBD'"):
        rasterize(**args, render_mode="RGBD", backend="torch")
    with pytest.raises(RenderInputError, match="panoramas must be 2:1"):
        rasterize(**args, camera_model="equirect", backend="torch")
    assert issubclass(RenderInputError, ValueError)
