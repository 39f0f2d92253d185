"""The photometric term: closed forms on flat images, and the fast SSIM against kornia's."""

from __future__ import annotations

import kornia
import pytest
import torch

from lhgs.context.render import Render
from lhgs.context.step import StepContext
from lhgs.errors import ConfigError
from lhgs.eval.metrics.ssim import SSIM_C1, ssim_map
from lhgs.registry import build_config
from lhgs.regularizer.photometric import SSIM_EPS, Photometric


def _ctx(image, target):
    render = Render(image=image, raw_image=image, alphas=torch.ones_like(image[..., :1]), depth=None, normals=None,
                    meta={})
    return StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(image.shape[0]), cameras=None,
                       train_cameras=None, target=target, render=render)


def test_identical_images_give_zero():
    image = torch.rand(2, 24, 32, 3, generator=torch.Generator().manual_seed(0))
    assert abs(Photometric().loss(_ctx(image, image.clone())).item()) < 1e-6


@pytest.mark.parametrize("mu, c, lam", [(0.3, 0.1, 0.2), (0.05, 0.4, 0.2), (0.6, -0.25, 0.7)])
def test_constant_offset_matches_closed_form(mu, c, lam):
    # Flat images have no variance, so SSIM reduces to its luminance factor. float64: in
    # float32 the variance E[x²] - E[x]² cancels to ~1e-8, which is 1e-5 of c2 (kornia too).
    target = torch.full((1, 20, 30, 3), mu, dtype=torch.float64)
    ssim = (2 * mu * (mu + c) + SSIM_C1) / (mu**2 + (mu + c) ** 2 + SSIM_C1)
    expected = (1 - lam) * abs(c) + lam * (1 - ssim)
    for dtype, tol in ((torch.float64, 1e-8), (torch.float32, 1e-4)):
        image = (target + c).to(dtype).requires_grad_(True)
        loss = Photometric(ssim_lambda=lam).loss(_ctx(image, target.to(dtype)))
        assert loss.item() == pytest.approx(expected, abs=tol)
        loss.backward()
        assert torch.isfinite(image.grad).all() and image.grad.abs().sum() > 0


def test_pure_l1_when_lambda_is_zero():
    g = torch.Generator().manual_seed(1)
    image, target = torch.rand(3, 10, 12, 3, generator=g), torch.rand(3, 10, 12, 3, generator=g)
    loss = Photometric(ssim_lambda=0.0).loss(_ctx(image, target))
    assert loss.item() == pytest.approx((image - target).abs().mean().item(), abs=1e-7)


@pytest.mark.parametrize("shape", [(1, 3, 120, 160), (2, 3, 33, 47), (1, 3, 4, 7), (1, 1, 1, 5)])
def test_fast_ssim_equals_kornia(shape):
    g = torch.Generator().manual_seed(2)
    x = torch.rand(shape, generator=g).requires_grad_(True)
    y = (0.7 * x.detach() + 0.3 * torch.rand(shape, generator=g)).requires_grad_(True)
    ours, ref = ssim_map(x, y, eps=SSIM_EPS), kornia.metrics.ssim(x, y, 11)
    torch.testing.assert_close(ours, ref, rtol=0, atol=2e-5)
    assert (ours.mean() - ref.mean()).abs().item() < 1e-5
    ours_grads = torch.autograd.grad(ours.mean(), (x, y))
    ref_grads = torch.autograd.grad(ref.mean(), (x, y))
    for a, b in zip(ours_grads, ref_grads):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-7)


def test_config_rejects_lambda_outside_unit_interval():
    assert build_config("regularizer", {"name": "photometric"}).weight == 1.0
    with pytest.raises(ConfigError, match="ssim_lambda"):
        build_config("regularizer", {"name": "photometric", "ssim_lambda": 1.5})
