"""The photometric term L_color = (1 - λ)·L1 + λ·(1 - SSIM) (3DGS; PAPER_FACTS §4, λ = 0.2).

It compares the tone-corrected render with the captured image. SSIM is kornia's
(``kornia.metrics.ssim``: 11-tap Gaussian window, σ = 1.5, reflect padding, c1 = 0.01²,
c2 = 0.03², eps 1e-12 in the denominator), computed here with the same window applied as
two dense band matrices (reflect padding folded in) instead of two depthwise convolutions:
the same linear filter, so the map agrees with kornia's to float32 rounding (~1e-6), but
forward+backward at 160x120 costs about 2.5x less CPU time, and the term runs every step.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch
from torch import Tensor

from lhgs.config import require_non_negative
from lhgs.regularizer.base import Needs
from lhgs.registry import register
from lhgs.train.context import StepContext

SSIM_WINDOW = 11  # taps; kornia's and 3DGS's window
SSIM_SIGMA_PX = 1.5  # the Gaussian's standard deviation (pixels), fixed by the SSIM paper
SSIM_C1 = 0.01**2  # stabilisers for a data range of 1
SSIM_C2 = 0.03**2
SSIM_EPS = 1e-12  # kornia's denominator term, kept so both give the same value


@register("regularizer", "photometric")
@dataclass(frozen=True)
class Photometric:
    # L_color is the unweighted base of the loss; the geometric terms are weighted against it.
    weight: float = 1.0
    # Share of D-SSIM in L_color (3DGS and LighthouseGS: 0.8·L1 + 0.2·D-SSIM).
    ssim_lambda: float = 0.2

    def validate(self) -> None:
        require_non_negative(self, "weight")
        if not 0.0 <= self.ssim_lambda <= 1.0:
            raise ValueError(f"ssim_lambda = {self.ssim_lambda}: must lie in [0, 1]")

    def needs(self) -> Needs:
        return Needs()

    def loss(self, ctx: StepContext) -> Tensor:
        return self.value(ctx.render.image, ctx.target)

    def value(self, image: Tensor, target: Tensor) -> Tensor:
        """The term for renders ``image`` and captures ``target`` [C, H, W, 3] (display colours)."""
        l1 = (image - target).abs().mean()
        ssim = ssim_map(image.permute(0, 3, 1, 2), target.permute(0, 3, 1, 2)).mean()
        return (1.0 - self.ssim_lambda) * l1 + self.ssim_lambda * (1.0 - ssim)


def ssim_map(x: Tensor, y: Tensor) -> Tensor:
    """Per-pixel SSIM [B, K, H, W] of images [B, K, H, W] in [0, 1]; kornia's map, window 11, 'same' size."""
    h, w = x.shape[-2:]
    rows = _blur_matrix(h, x.device, x.dtype)  # [H, H]
    cols_t = _blur_matrix(w, x.device, x.dtype).T  # [W, W]
    # All five moments in one batch, so each direction is one matmul.
    moments = rows @ torch.cat([x, y, x * x, y * y, x * y], dim=1) @ cols_t
    mu_x, mu_y, xx, yy, xy = moments.chunk(5, dim=1)
    mu_xy, mu_xx, mu_yy = mu_x * mu_y, mu_x * mu_x, mu_y * mu_y
    num = (2.0 * mu_xy + SSIM_C1) * (2.0 * (xy - mu_xy) + SSIM_C2)
    den = (mu_xx + mu_yy + SSIM_C1) * ((xx - mu_xx) + (yy - mu_yy) + SSIM_C2)
    return num / (den + SSIM_EPS)


@functools.lru_cache(maxsize=16)
def _blur_matrix(n: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """[n, n] matrix of the 1D Gaussian window over a reflect-padded axis of length n (row i = output i)."""
    radius = SSIM_WINDOW // 2
    offsets = torch.arange(-radius, radius + 1, dtype=torch.float64)
    taps = torch.exp(-(offsets**2) / (2.0 * SSIM_SIGMA_PX**2))
    taps = taps / taps.sum()
    out = torch.arange(n)[:, None].expand(n, SSIM_WINDOW)
    src = _reflect(out + offsets.long()[None, :], n)
    matrix = torch.zeros(n, n, dtype=torch.float64)
    matrix.index_put_((out, src), taps.expand(n, -1), accumulate=True)
    return matrix.to(device=device, dtype=dtype)


def _reflect(index: Tensor, n: int) -> Tensor:
    """Indices reflected into [0, n) without repeating the edge (torch's 'reflect'), repeatedly if needed."""
    if n == 1:
        return torch.zeros_like(index)
    period = 2 * (n - 1)
    index = index.remainder(period)
    return torch.where(index >= n, period - index, index)
