"""L_d2n: back-projected depth against a normal, on planes with known geometry."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.render import Render
from lhgs.context.step import Priors, StepContext
from lhgs.errors import ConfigError
from lhgs.registry import build_config
from lhgs.regularizer.depth_normal import DepthNormal, camera_rays

H, W = 24, 32
FX, FY, CX, CY = 40.0, 36.0, 15.0, 13.0  # deliberately anisotropic and off-centre


def _Ks(C=1):
    return torch.tensor([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]]).expand(C, 3, 3).clone()


def _ctx(depth, prior=None, rendered=None, alphas=None, Ks=None):
    C = depth.shape[0]
    alphas = torch.ones_like(depth) if alphas is None else alphas
    render = Render(image=None, raw_image=None, alphas=alphas, depth=depth, normals=rendered, meta={})
    cameras = Cameras(viewmats=torch.eye(4).expand(C, 4, 4), Ks=_Ks(C) if Ks is None else Ks, width=W, height=H)
    return StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(C), cameras=cameras,
                       train_cameras=None, target=None, render=render, priors=Priors(normal=prior))


def _rays():
    """Pixel-centre rays (x/z, y/z) [H, W] of the test camera, written out independently of the code."""
    rx = (torch.arange(W, dtype=torch.float64) + 0.5 - CX) / FX
    ry = (torch.arange(H, dtype=torch.float64) + 0.5 - CY) / FY
    return rx[None, :].expand(H, W), ry[:, None].expand(H, W)


def _plane_depth(z0, a, b):
    """z-depth [1, H, W, 1] of the plane z = z0 + a·x + b·y (camera frame): z = z0 / (1 - a·rx - b·ry)."""
    rx, ry = _rays()
    return (z0 / (1.0 - a * rx - b * ry))[None, :, :, None].float()


def _field(normal, C=1):
    return torch.tensor(normal, dtype=torch.float32).expand(C, H, W, 3).clone()


def test_back_projection_through_pixel_centres():
    depth = torch.full((1, H, W, 1), 2.0)
    points = depth * camera_rays(_Ks(), W, H, depth.dtype)
    rx, ry = _rays()
    torch.testing.assert_close(points[0, ..., 0], 2.0 * rx.float())
    torch.testing.assert_close(points[0, ..., 1], 2.0 * ry.float())
    assert (points[..., 2] == 2.0).all()


def test_fronto_parallel_plane_with_facing_prior_gives_zero():
    depth = torch.full((2, H, W, 1), 1.7)
    assert DepthNormal().loss(_ctx(depth, prior=_field((0.0, 0.0, -1.0), C=2))).item() == pytest.approx(0.0, abs=1e-7)


@pytest.mark.parametrize("a, b", [(0.4, 0.0), (-0.3, 0.25)])
def test_tilted_plane_with_its_normal_gives_zero(a, b):
    # z - a·x - b·y = z0 has normal (a, b, -1) up to length, facing the camera at the origin.
    normal = torch.tensor([a, b, -1.0]) / math.sqrt(1 + a * a + b * b)
    depth = _plane_depth(1.5, a, b).requires_grad_(True)
    loss = DepthNormal().loss(_ctx(depth, prior=_field(tuple(normal.tolist()))))
    assert loss.item() == pytest.approx(0.0, abs=1e-5)
    loss.backward()
    assert torch.isfinite(depth.grad).all()


@pytest.mark.parametrize("theta", [0.2, 0.9])
def test_fronto_parallel_plane_with_tilted_normal(theta):
    # P(x+1) - P(x) = (z0/fx, 0, 0) and P(y+1) - P(y) = (0, z0/fy, 0): only the x term sees a tilt about y.
    z0 = 2.5
    prior = _field((math.sin(theta), 0.0, -math.cos(theta)))
    loss = DepthNormal().loss(_ctx(torch.full((1, H, W, 1), z0), prior=prior))
    assert loss.item() == pytest.approx(z0 * math.sin(theta) / FX, rel=1e-5)


def test_views_with_their_own_intrinsics_are_pooled():
    theta, z0 = 0.5, 2.0
    Ks = _Ks(2)
    Ks[1, 0, 0] = 2 * FX
    prior = _field((math.sin(theta), 0.0, -math.cos(theta)), C=2)
    loss = DepthNormal().loss(_ctx(torch.full((2, H, W, 1), z0), prior=prior, Ks=Ks))
    assert loss.item() == pytest.approx(0.5 * (z0 * math.sin(theta) / FX + z0 * math.sin(theta) / (2 * FX)), rel=1e-5)


def test_tilted_plane_with_fronto_normal_sees_the_depth_steps():
    # With N = (0, 0, -1) each term is |Δz|; z depends on the column only, so the y term is 0.
    z0, a = 1.5, 0.4
    rx, _ = _rays()
    z = z0 / (1.0 - a * rx[0])  # [W]
    expected = (z[1:] - z[:-1]).abs().mean().item()
    loss = DepthNormal().loss(_ctx(_plane_depth(z0, a, 0.0), prior=_field((0.0, 0.0, -1.0))))
    assert loss.item() == pytest.approx(expected, rel=1e-4)


def test_rendered_normal_source_ignores_the_prior():
    a = 0.4
    normal = (a / math.sqrt(1 + a * a), 0.0, -1.0 / math.sqrt(1 + a * a))
    depth = _plane_depth(1.5, a, 0.0)
    rendered = _field(normal).requires_grad_(True)
    wrong_prior = _field((0.0, 0.0, -1.0))
    term = DepthNormal(normal_source="rendered")
    assert term.needs().normals and not term.needs().prior_normal
    loss = term.loss(_ctx(depth, prior=wrong_prior, rendered=rendered))
    assert loss.item() == pytest.approx(0.0, abs=1e-5)
    assert DepthNormal().loss(_ctx(depth, prior=wrong_prior)).item() > 1e-3
    loss.backward()
    assert rendered.grad is not None and torch.isfinite(rendered.grad).all()


def test_uncovered_pixels_and_missing_priors_are_skipped():
    depth = torch.full((1, H, W, 1), 2.0)
    alphas = torch.ones(1, H, W, 1)
    depth[:, :, W // 2 :] = 1e3  # junk where nothing was rendered
    alphas[:, :, W // 2 :] = 0.0
    prior = _field((0.0, 0.0, -1.0))
    prior[:, : H // 2] = 0.0  # no prior estimate in the top half
    depth[:, : H // 2] = 5.0  # a depth step the prior cannot judge there
    assert DepthNormal().loss(_ctx(depth, prior=prior, alphas=alphas)).item() == pytest.approx(0.0, abs=1e-7)


def test_empty_mask_gives_a_differentiable_zero():
    depth = torch.full((1, H, W, 1), 2.0, requires_grad=True)
    loss = DepthNormal().loss(_ctx(depth, prior=_field((0.0, 0.0, -1.0)), alphas=torch.zeros(1, H, W, 1)))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(depth.grad).all()


def test_config_choices():
    assert build_config("regularizer", {"name": "depth_normal"}).needs().prior_normal
    with pytest.raises(ConfigError, match="normal_source"):
        build_config("regularizer", {"name": "depth_normal", "normal_source": "dsine"})
