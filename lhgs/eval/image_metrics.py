"""PSNR and SSIM of one rendered image against its ground truth, both sRGB in [0, 1].

SSIM reproduces scikit-image's ``structural_similarity(gt, pred, channel_axis=-1,
gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0)``: the
Wang et al. (2004) definition that 3DGS-style papers report. It is computed in torch
(float64) so scoring a folder of renders stays fast; tests/test_eval_image_metrics.py
checks it against scikit-image.
"""

from __future__ import annotations

import math

import numpy as np
import torch

# Floor of the MSE in PSNR: identical images score 100 dB instead of inf, which tables,
# means and JSON cannot hold. Real renders at 8 bits stay far below (quantisation alone
# costs about 59 dB).
MSE_FLOOR = 1e-10

# Wang et al.'s constants, as scikit-image's defaults.
K1, K2 = 0.01, 0.03
# Gaussian window: sigma 1.5 px, truncated at 3.5 sigma as scikit-image does, which
# gives 11 taps (radius 5).
SIGMA_PX = 1.5
RADIUS_PX = int(3.5 * SIGMA_PX + 0.5)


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
    if a.ndim != 3 or min(a.shape[:2]) < 2 * RADIUS_PX + 1:
        raise ValueError(f"ssim needs images [H, W, C] of at least 11x11 px, got {tuple(a.shape)}")
    x = a.permute(2, 0, 1)[None]  # [1, C, H, W]
    y = b.permute(2, 0, 1)[None]
    stats = _gaussian_blur_valid(torch.cat([x, y, x * x, y * y, x * y], dim=1))
    mx, my, mxx, myy, mxy = stats.chunk(5, dim=1)  # each [1, C, H - 10, W - 10]
    cov_norm = 1.0
    if sample_covariance:
        taps = (2 * RADIUS_PX + 1) ** 2
        cov_norm = taps / (taps - 1)
    vx = cov_norm * (mxx - mx * mx)
    vy = cov_norm * (myy - my * my)
    vxy = cov_norm * (mxy - mx * my)
    c1, c2 = K1**2, K2**2  # data range 1
    s = (2 * mx * my + c1) * (2 * vxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    # scikit-image averages each channel's map, then the channels: the same as one mean
    # because every channel's map has the same size.
    return float(s.mean().item())


def _gaussian_blur_valid(images: torch.Tensor) -> torch.Tensor:
    """Separable Gaussian filter without padding: [1, K, H, W] -> [1, K, H - 10, W - 10].

    Each 1-D pass is a product with a banded matrix: on CPU in float64 that is several
    times faster than a grouped convolution.
    """
    h, w = images.shape[-2:]
    return _band(h, images).T @ images @ _band(w, images)


def _band(n: int, like: torch.Tensor) -> torch.Tensor:
    """[n, n - 10] matrix whose column j holds the normalised 11-tap Gaussian at rows j..j+10."""
    taps = torch.arange(-RADIUS_PX, RADIUS_PX + 1, dtype=like.dtype, device=like.device)
    kernel = torch.exp(-0.5 * (taps / SIGMA_PX) ** 2)
    kernel = kernel / kernel.sum()
    m = n - 2 * RADIUS_PX
    band = torch.zeros(n, m, dtype=like.dtype, device=like.device)
    cols = torch.arange(m, device=like.device)
    for i, k in enumerate(kernel):
        band[cols + i, cols] = k
    return band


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
