"""The fused photometric pass against kornia's SSIM and the torch form, its invariants, its ids."""

from __future__ import annotations

import kornia
import numba
import pytest
import torch

from lhgs.regularizer.photometric import SSIM_EPS, Photometric
from lhgs.regularizer.photometric_fused import band
from lhgs.train.config import load_train_config, resolved


def _kornia_term(image, target, lam):
    """L_color through kornia's SSIM map and torch's L1, in float64 (the reference)."""
    x, y = image.double().permute(0, 3, 1, 2), target.double().permute(0, 3, 1, 2)
    ssim = kornia.metrics.ssim(x, y, 11, eps=SSIM_EPS).mean()
    return (1 - lam) * (x - y).abs().mean() + lam * (1 - ssim)


def _pair(shape, seed):
    g = torch.Generator().manual_seed(seed)
    target = torch.rand(shape, generator=g)
    image = (0.7 * target + 0.3 * torch.rand(shape, generator=g)).requires_grad_(True)
    return image, target


@pytest.mark.parametrize("shape", [(1, 120, 160, 3), (2, 33, 47, 3), (1, 4, 7, 3), (1, 1, 5, 3), (1, 11, 12, 3)])
@pytest.mark.parametrize("lam", [0.2, 1.0])
def test_value_and_gradient_equal_kornia(shape, lam):
    image, target = _pair(shape, 0)
    fused = Photometric(ssim_lambda=lam, fused=True).value(image, target)
    (grad,) = torch.autograd.grad(fused, image)
    ref_image = image.detach().double().requires_grad_(True)
    ref = _kornia_term(ref_image, target, lam)
    (ref_grad,) = torch.autograd.grad(ref, ref_image)
    assert fused.dtype == torch.float32 and fused.shape == ()
    assert abs(fused.item() - ref.item()) < 1e-6
    # Per-pixel gradients are ~1/(pixels) in size: compare against their scale.
    scale = ref_grad.abs().max().item()
    assert (grad.double() - ref_grad).abs().max().item() < 1e-5 * scale


def test_agrees_with_the_torch_form():
    image, target = _pair((1, 120, 160, 3), 1)
    torch_form = Photometric().value(image, target)
    fused = Photometric(fused=True).value(image, target)
    g_torch, = torch.autograd.grad(torch_form, image)
    g_fused, = torch.autograd.grad(fused, image)
    assert abs(fused.item() - torch_form.item()) < 1e-6
    torch.testing.assert_close(g_fused, g_torch, rtol=1e-4, atol=1e-4 * g_torch.abs().max().item())


def test_identical_images_give_zero_loss_and_zero_gradient():
    image, _ = _pair((1, 24, 32, 3), 2)
    loss = Photometric(fused=True).value(image, image.detach().clone())
    (grad,) = torch.autograd.grad(loss, image)
    assert abs(loss.item()) < 1e-6
    assert grad.abs().max().item() < 1e-7  # SSIM is at its maximum; L1's sign is 0


def test_flat_images_stay_finite():
    target = torch.full((1, 20, 30, 3), 0.3)
    image = torch.full((1, 20, 30, 3), 0.4, requires_grad=True)
    loss = Photometric(fused=True).value(image, target)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(image.grad).all() and image.grad.abs().sum() > 0


def test_same_bits_at_any_thread_count():
    image, target = _pair((2, 48, 64, 3), 3)
    outputs = []
    before = numba.get_num_threads()
    try:
        for threads in (1, before):
            numba.set_num_threads(threads)
            loss = Photometric(fused=True).value(image, target)
            outputs.append((loss.detach(), torch.autograd.grad(loss, image)[0]))
    finally:
        numba.set_num_threads(before)
    assert torch.equal(outputs[0][0], outputs[1][0]) and torch.equal(outputs[0][1], outputs[1][1])


@pytest.mark.parametrize("n", [1, 2, 5, 11, 12, 160])
def test_band_operators_equal_the_dense_window(n):
    from lhgs.eval.metrics.ssim import blur_matrix

    dense = blur_matrix(n, torch.device("cpu"), torch.float64).float().numpy()
    for transpose, matrix in ((False, dense), (True, dense.T)):
        taps, lo, hi, ptr, idx, weight = band(n, transpose)
        rebuilt = torch.zeros(n, n)
        for row in range(n):
            rebuilt[row, idx[ptr[row]:ptr[row + 1]]] = torch.from_numpy(weight[ptr[row]:ptr[row + 1]])
        assert torch.equal(rebuilt, torch.from_numpy(matrix))
        for row in range(lo, hi + 1):  # the unrolled rows: the plain taps centred on the row
            assert torch.equal(rebuilt[row, row - 5:row + 6], torch.from_numpy(taps))


def test_the_option_leaves_run_ids_alone_at_its_default():
    plain = load_train_config("lighthousegs", "smoke")
    fused = load_train_config("lighthousegs", "smoke", ["regularizer.photometric.fused=true"])
    assert "fused" not in resolved(plain, identity=True)["regularizer"]["photometric"]
    assert resolved(plain)["regularizer"]["photometric"]["fused"] is False  # config.json says it
    assert resolved(fused, identity=True)["regularizer"]["photometric"]["fused"] is True
    assert "fused_losses" not in resolved(plain, identity=True) and resolved(plain)["fused_losses"] is False


def test_one_switch_fuses_every_term_that_has_a_pass():
    cfg = load_train_config("lighthousegs", "smoke", ["fused_losses=true"])
    terms = resolved(cfg)["regularizer"]
    assert {name for name, term in terms.items() if term.get("fused")} == {
        "photometric", "normal_cos", "normal_smooth", "depth_normal"}
    assert "fused" not in terms["flatness"]  # a per-Gaussian term: nothing to fuse


def test_float64_images_take_the_float32_pass_and_get_float64_gradients():
    image, target = _pair((1, 20, 30, 3), 5)
    image64 = image.detach().double().requires_grad_(True)
    loss = Photometric(fused=True).value(image64, target.double())
    (grad,) = torch.autograd.grad(loss, image64)
    assert loss.dtype == grad.dtype == torch.float64
    assert abs(loss.item() - _kornia_term(image64.detach(), target, 0.2).item()) < 1e-6
