"""The SSIM map (Wang et al. 2004) shared by the evaluation metric and the photometric loss.

One 11-tap Gaussian window (sigma 1.5 px, 3DGS's, kornia's and scikit-image's with
``gaussian_weights=True``), applied along each axis as a dense [n, n] matrix with reflect
padding folded in, so the five local moments of a batch cost two matmuls. Rows at least the
window radius from the border never touch the padding: cropping them gives the unpadded
("valid") filter that scikit-image averages over. The loss uses the whole 'same'-size map
(kornia's, with its 1e-12 in the denominator); the metric crops the border and uses no eps.
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor

SSIM_WINDOW = 11  # taps
SSIM_RADIUS_PX = SSIM_WINDOW // 2  # 5: scikit-image's truncation at 3.5 sigma gives the same
SSIM_SIGMA_PX = 1.5  # the Gaussian's standard deviation (pixels), fixed by the SSIM paper
SSIM_C1 = 0.01**2  # stabilisers for a data range of 1 (K1 = 0.01, K2 = 0.03)
SSIM_C2 = 0.03**2


def ssim_map(x: Tensor, y: Tensor, eps: float = 0.0, cov_norm: float = 1.0) -> Tensor:
    """Per-pixel SSIM [B, K, H, W] of images [B, K, H, W] in [0, 1], 'same' size, reflect padding.

    ``eps`` is added to the denominator (kornia: 1e-12); ``cov_norm`` scales the (co)variances
    (scikit-image's sample covariance: taps / (taps - 1))."""
    h, w = x.shape[-2:]
    rows = blur_matrix(h, x.device, x.dtype)  # [H, H]
    cols_t = blur_matrix(w, x.device, x.dtype).T  # [W, W]
    # All five moments in one batch, so each direction is one matmul.
    moments = rows @ torch.cat([x, y, x * x, y * y, x * y], dim=1) @ cols_t
    mu_x, mu_y, xx, yy, xy = moments.chunk(5, dim=1)
    mu_xy, mu_xx, mu_yy = mu_x * mu_y, mu_x * mu_x, mu_y * mu_y
    num = (2.0 * mu_xy + SSIM_C1) * (2.0 * cov_norm * (xy - mu_xy) + SSIM_C2)
    den = (mu_xx + mu_yy + SSIM_C1) * (cov_norm * (xx - mu_xx) + cov_norm * (yy - mu_yy) + SSIM_C2)
    return num / (den + eps)


@functools.lru_cache(maxsize=16)
def blur_matrix(n: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """[n, n] matrix of the 1D Gaussian window over a reflect-padded axis of length n (row i = output i)."""
    taps, offsets = window_taps(), torch.arange(-SSIM_RADIUS_PX, SSIM_RADIUS_PX + 1)
    out = torch.arange(n)[:, None].expand(n, SSIM_WINDOW)
    src = _reflect(out + offsets[None, :], n)
    matrix = torch.zeros(n, n, dtype=torch.float64)
    matrix.index_put_((out, src), taps.expand(n, -1), accumulate=True)
    return matrix.to(device=device, dtype=dtype)


def window_taps() -> Tensor:
    """The window's [11] float64 taps, normalised to sum 1 (symmetric: tap k = tap 10 - k)."""
    offsets = torch.arange(-SSIM_RADIUS_PX, SSIM_RADIUS_PX + 1, dtype=torch.float64)
    taps = torch.exp(-(offsets**2) / (2.0 * SSIM_SIGMA_PX**2))
    return taps / taps.sum()


def _reflect(index: Tensor, n: int) -> Tensor:
    """Indices reflected into [0, n) without repeating the edge (torch's 'reflect'), repeatedly if needed."""
    if n == 1:
        return torch.zeros_like(index)
    period = 2 * (n - 1)
    index = index.remainder(period)
    return torch.where(index >= n, period - index, index)
