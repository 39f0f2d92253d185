"""PSNR has its closed form and its 100 dB cap; SSIM equals scikit-image's on random and
smooth images of several sizes, for both covariance conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from lhgs.eval.metrics.image_metrics import psnr, ssim


def _smooth_image(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Gradients and a sinusoid plus noise: image-like statistics, values in [0, 1]."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    base = np.stack([xx / w, yy / h, 0.5 + 0.3 * np.sin(xx / 5.0 + yy / 7.0)], axis=-1)
    return np.clip(base + 0.02 * rng.standard_normal(base.shape), 0.0, 1.0)


def test_psnr_closed_form_and_cap():
    gt = np.zeros((8, 6, 3))
    assert psnr(np.full_like(gt, 0.1), gt) == pytest.approx(20.0, abs=1e-12)  # MSE 0.01
    pred = gt.copy()
    pred[0, 0, 0] = 1.0  # MSE 1 / 144
    assert psnr(pred, gt) == pytest.approx(10.0 * math.log10(144.0), abs=1e-12)
    assert psnr(gt, gt) == 100.0
    assert psnr(torch.tensor(pred, dtype=torch.float32), torch.tensor(gt)) == pytest.approx(psnr(pred, gt), abs=1e-5)


@pytest.mark.parametrize("size", [(48, 64), (120, 160), (11, 11), (33, 17)])
@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("sample_covariance", [False, True])
def test_ssim_equals_scikit_image(size, smooth, sample_covariance):
    rng = np.random.default_rng(size[0] * 7 + smooth)
    gt = _smooth_image(rng, *size) if smooth else rng.random((*size, 3))
    pred = np.clip(gt + 0.05 * rng.standard_normal(gt.shape), 0.0, 1.0)
    ref = structural_similarity(
        gt, pred, channel_axis=-1, gaussian_weights=True, sigma=1.5,
        use_sample_covariance=sample_covariance, data_range=1.0,
    )
    assert ssim(pred, gt, sample_covariance=sample_covariance) == pytest.approx(ref, abs=1e-10)


def test_ssim_float32_tensors_and_invariants():
    rng = np.random.default_rng(3)
    gt = _smooth_image(rng, 120, 160).astype(np.float32)
    pred = rng.random(gt.shape).astype(np.float32)
    ref = structural_similarity(gt, pred, channel_axis=-1, gaussian_weights=True, sigma=1.5,
                                use_sample_covariance=False, data_range=1.0)
    assert ssim(torch.from_numpy(pred), torch.from_numpy(gt)) == pytest.approx(ref, abs=1e-5)
    assert ssim(gt, gt) == pytest.approx(1.0, abs=1e-12)
    assert ssim(pred, gt) == pytest.approx(ssim(gt, pred), abs=1e-12)  # symmetric
    # The two covariance conventions are told apart at the 1e-3 level on image-like
    # content, far above the 1e-10 agreement with scikit-image tested above.
    noisy = np.clip(gt + 0.05 * rng.standard_normal(gt.shape), 0.0, 1.0)
    assert abs(ssim(noisy, gt) - ssim(noisy, gt, sample_covariance=True)) > 1e-4


def test_ssim_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        ssim(np.zeros((20, 20, 3)), np.zeros((20, 21, 3)))
    with pytest.raises(ValueError, match="11x11"):
        ssim(np.zeros((10, 20, 3)), np.zeros((10, 20, 3)))
