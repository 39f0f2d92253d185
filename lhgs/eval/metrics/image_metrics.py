"""PSNR and SSIM of one rendered image against its ground truth, both sRGB in [0, 1].

SSIM reproduces scikit-image's ``structural_similarity(gt, pred, channel_axis=-1,
gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0)``: the
Wang et al. (2004) definition that 3DGS-style papers report. It is computed in torch
(float64) so scoring a folder of renders stays fast; tests/eval/test_eval_image_metrics.py
checks it against scikit-image.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from lhgs.eval.metrics.ssim import SSIM_RADIUS_PX, SSIM_WINDOW, ssim_map

# Floor of the MSE in PSNR: identical images score 100 dB instead of inf, which tables,
# means and JSON cannot hold. Real renders at 8 bits stay far below (quantisation alone
# costs about 59 dB).
MSE_FLOOR = 1e-10



def psnr(pred, gt) -> float:
    """PSNR in dB of ``pred`` against ``gt`` (arrays or tensors [H, W, 3], values in
    [0, 1], data range 1): MSE over all pixels and channels, floored at ``MSE_FLOOR`` so
    identical images give 100 dB."""
    a, b = _pair(pred, gt)
    mse = torch.mean((a - b) ** 2).item()
    return -10.0 * math.log10(max(mse, MSE_FLOOR))


def ssim(pred, gt, sample_covariance: bool = False) -> float:
    """Mean SSIM of ``pred`` against ``gt`` (arrays or tensors [H, W, C], values in [0, 1]).

    Matches scikit-image's ``structural_similarity`` with ``channel_axis=-1,
    gaussian_weights=True, sigma=1.5, data_range=1.0`` and ``use_sample_covariance``
    equal to ``sample_covariance``. The default (False, population covariance) is Wang
    et al.'s and the 3DGS convention; scikit-image's own default for that flag is True,
    which scales the (co)variances by 121/120 and moves SSIM by up to about 1e-3 on
    image-like content (either way).

    Like scikit-image, the SSIM map is averaged only over pixels at least 5 px (the
    window radius) from the border, where the window never leaves the image; so the
    padding mode does not matter and a 'valid' convolution gives the same values. 3DGS's
    own ``ssim`` instead zero-pads and averages over every pixel, which scores 0.01 to 0.05
    higher at 160x120 on noisy smooth images (the zero padding agrees in both images).
    """
    a, b = _pair(pred, gt)
    if a.ndim != 3 or min(a.shape[:2]) < SSIM_WINDOW:
        raise ValueError(f"ssim needs images [H, W, C] of at least 11x11 px, got {tuple(a.shape)}")
    x = a.permute(2, 0, 1)[None]  # [1, C, H, W]
    y = b.permute(2, 0, 1)[None]
    cov_norm = SSIM_WINDOW**2 / (SSIM_WINDOW**2 - 1) if sample_covariance else 1.0
    r = SSIM_RADIUS_PX  # the border where the window would leave the image
    s = ssim_map(x, y, cov_norm=cov_norm)[..., r:-r, r:-r]
    # scikit-image averages each channel's map, then the channels: the same as one mean
    # because every channel's map has the same size.
    return float(s.mean().item())


def _pair(pred, gt) -> tuple[torch.Tensor, torch.Tensor]:
    """Both images as float64 tensors on ``pred``'s device, checked to have one shape."""
    a = _as_float64(pred)
    b = _as_float64(gt).to(a.device)
    if a.shape != b.shape:
        raise ValueError(f"pred {tuple(a.shape)} and gt {tuple(b.shape)} differ in shape")
    return a, b


def _as_float64(image) -> torch.Tensor:
    if isinstance(image, torch.Tensor):
        return image.detach().to(torch.float64)
    return torch.from_numpy(np.asarray(image, dtype=np.float64))
