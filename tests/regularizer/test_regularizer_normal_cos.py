"""L_cos: 1 - cos between rendered and prior normals, over covered pixels with a prior."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.context.render import Render
from lhgs.context.step import Priors, StepContext
from lhgs.regularizer.normal_cos import NormalCos

H, W = 12, 16


def _ctx(rendered, prior, alphas=None):
    alphas = torch.ones_like(rendered[..., :1]) if alphas is None else alphas
    render = Render(image=None, raw_image=None, alphas=alphas, depth=None, normals=rendered, meta={})
    return StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(rendered.shape[0]), cameras=None,
                       train_cameras=None, target=None, render=render, priors=Priors(normal=prior))


def _field(C, normal):
    return torch.tensor(normal, dtype=torch.float32).expand(C, H, W, 3).clone()


def _tilted(theta):
    return (math.sin(theta), 0.0, -math.cos(theta))  # the camera-facing normal turned by theta about y


def test_prior_equal_to_render_gives_zero():
    g = torch.Generator().manual_seed(0)
    normals = torch.nn.functional.normalize(torch.randn(2, H, W, 3, generator=g), dim=-1)
    assert abs(NormalCos().loss(_ctx(normals, normals.clone())).item()) < 1e-6


@pytest.mark.parametrize("theta", [0.1, 0.7, math.pi / 2, 2.5])
def test_uniform_tilt_gives_one_minus_cos(theta):
    rendered = _field(2, (0.0, 0.0, -1.0)).requires_grad_(True)
    loss = NormalCos().loss(_ctx(rendered, _field(2, _tilted(theta))))
    assert loss.item() == pytest.approx(1.0 - math.cos(theta), abs=1e-6)
    loss.backward()
    assert torch.isfinite(rendered.grad).all()


def test_only_covered_pixels_with_a_prior_count():
    rendered = _field(1, (0.0, 0.0, -1.0))
    prior = _field(1, _tilted(0.4))
    alphas = torch.ones(1, H, W, 1)
    alphas[:, :, : W // 2] = 0.2  # left half: too faint to count
    prior[:, :3, W // 2 :] = torch.tensor(_tilted(2.0))  # top-right rows: another tilt
    prior[:, 3:6, W // 2 :] = 0.0  # no prior estimate there
    counted_other, counted_main = 3 * (W // 2), (H - 6) * (W // 2)
    total = counted_other * (1 - math.cos(2.0)) + counted_main * (1 - math.cos(0.4))
    expected = total / (counted_other + counted_main)
    assert NormalCos().loss(_ctx(rendered, prior, alphas)).item() == pytest.approx(expected, abs=1e-6)


def test_views_are_pooled_by_pixel():
    rendered = _field(2, (0.0, 0.0, -1.0))
    prior = torch.cat([_field(1, _tilted(0.3)), _field(1, _tilted(1.1))])
    expected = 1.0 - 0.5 * (math.cos(0.3) + math.cos(1.1))
    assert NormalCos().loss(_ctx(rendered, prior)).item() == pytest.approx(expected, abs=1e-6)


def test_empty_mask_gives_a_differentiable_zero():
    rendered = torch.zeros(1, H, W, 3, requires_grad=True)  # nothing rendered
    loss = NormalCos().loss(_ctx(rendered, _field(1, (0.0, 0.0, -1.0)), torch.zeros(1, H, W, 1)))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(rendered.grad).all()
