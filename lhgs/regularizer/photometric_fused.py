"""L_color = (1 - λ)·L1 + λ·(1 - SSIM) in one compiled pass forward and one backward.

The same term as ``Photometric``'s torch form (``lhgs.eval.metrics.ssim.ssim_map``: kornia's
SSIM, 11-tap Gaussian window, reflect padding, eps 1e-12 in the denominator), computed with the
window applied as what it is, a band of 11 taps per output, instead of dense [n, n] matrices
through autograd. At 160x120 the dense matrices spend about 13x the multiplies the band needs,
and the torch form adds some forty small ops and their backward nodes a step.

Forward, per image row: the vertical pass of the five moments (x, y, x², y², xy) over the rows
the window reaches, the horizontal pass, then per pixel the SSIM value and its derivatives with
respect to the three moments the render's gradient flows through (μx, E[x²], E[xy]). Backward:
those derivative maps pass back through the window's transpose (reflect padding makes it differ
from the window near the border), then the chain rule through the moments, plus L1's sign.

Every output is summed in one fixed order by one thread and the row sums are added in row order,
so the result is the same at any thread count. It is not the torch form's bits: the sums run in
another order (agreement ~1e-7 relative), which is why the fused pass is a named option
(``Photometric.fused``) and not the default.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
import torch
from torch import Tensor

from lhgs.eval.metrics.ssim import SSIM_C1, SSIM_C2, SSIM_RADIUS_PX, SSIM_WINDOW, blur_matrix, window_taps
from lhgs.render.kernel_inputs import kernel_arrays

_C1 = np.float32(SSIM_C1)
_C2 = np.float32(SSIM_C2)
_TWO = np.float32(2.0)
_R = SSIM_RADIUS_PX


@functools.lru_cache(maxsize=16)
def band(n: int, transpose: bool) -> tuple[np.ndarray, ...]:
    """The window along an axis of length ``n`` (or its transpose) as a band operator.

    Returns (taps [11], lo, hi, ptr [n + 1], idx, weight): rows lo..hi are the plain taps centred
    on the row (no padding reached, so the compiled pass unrolls them); every row is also listed in
    CSR form (``ptr``, ``idx``, ``weight``; reflected taps merged as in the dense matrix), which the
    border rows use. Weights are the dense matrix's, cast to float32."""
    dense = blur_matrix(n, torch.device("cpu"), torch.float64).numpy()
    if transpose:
        dense = dense.T
    rows, cols = np.nonzero(dense)
    ptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
    weight = dense[rows, cols].astype(np.float32)
    taps = window_taps().numpy()
    plain = [i for i in range(_R, n - _R) if ptr[i + 1] - ptr[i] == SSIM_WINDOW
             and np.array_equal(cols[ptr[i]:ptr[i + 1]], np.arange(i - _R, i + _R + 1))
             and np.array_equal(dense[i, i - _R:i + _R + 1], taps)]
    lo, hi = (plain[0], plain[-1]) if plain else (n, n - 1)
    assert plain == list(range(lo, hi + 1)), "the plain rows of a band are contiguous"
    return taps.astype(np.float32), lo, hi, ptr, cols.astype(np.int64), weight


@numba.njit(cache=True, inline="always")
def _along_row(src, dst, taps, lo, hi, ptr, idx, weight):
    """dst [W] = the band operator applied to src [W]: CSR at the borders, unrolled taps between."""
    for c in range(lo):
        acc = np.float32(0.0)
        for e in range(ptr[c], ptr[c + 1]):
            acc += weight[e] * src[idx[e]]
        dst[c] = acc
    if hi >= lo:
        # Contiguous shifted loads, so the loop vectorises: on views that start at the window's
        # first tap, every index is non-negative (numba wraps negative indices, a branch per load
        # that kept this loop scalar and five times slower), and the taps are held in registers.
        t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10 = (taps[0], taps[1], taps[2], taps[3], taps[4], taps[5],
                                                       taps[6], taps[7], taps[8], taps[9], taps[10])
        window, out = src[lo - _R:hi + _R + 1], dst[lo:hi + 1]
        for c in range(hi - lo + 1):
            out[c] = (t0 * window[c] + t1 * window[c + 1] + t2 * window[c + 2] + t3 * window[c + 3]
                      + t4 * window[c + 4] + t5 * window[c + 5] + t6 * window[c + 6] + t7 * window[c + 7]
                      + t8 * window[c + 8] + t9 * window[c + 9] + t10 * window[c + 10])
    for c in range(max(lo, hi + 1), src.shape[0]):
        acc = np.float32(0.0)
        for e in range(ptr[c], ptr[c + 1]):
            acc += weight[e] * src[idx[e]]
        dst[c] = acc


@numba.njit(cache=True, inline="always")
def _down_columns(maps, p, i, ptr, idx, weight, out):
    """out [K, W] = row i of the band operator along the columns of each map [K, P, H, W], plane p."""
    out[:] = 0.0
    for e in range(ptr[i], ptr[i + 1]):
        r, w = idx[e], weight[e]
        for k in range(maps.shape[0]):
            src, dst = maps[k, p, r], out[k]
            for c in range(dst.shape[0]):
                dst[c] += w * src[c]


@numba.njit(cache=True, parallel=True)
def _forward(x, y, v_ptr, v_idx, v_w, h_taps, h_lo, h_hi, h_ptr, h_idx, h_w, eps, d_mu, d_xx, d_xy, ssim_rows,
             l1_rows):
    """x, y [P, H, W] planes; fills the SSIM derivative maps d_* [P, H, W] and per-row sums [P*H]."""
    P, H, W = x.shape
    products = np.empty((5, P, H, W), dtype=np.float32)  # the five moments' integrands: x, y, x², y², xy
    for job in numba.prange(P * H):
        p, i = job // H, job % H
        for c in range(W):
            a, b = x[p, i, c], y[p, i, c]
            products[0, p, i, c], products[1, p, i, c] = a, b
            products[2, p, i, c], products[3, p, i, c], products[4, p, i, c] = a * a, b * b, a * b
    for job in numba.prange(P * H):
        p, i = job // H, job % H
        vert = np.empty((5, W), dtype=np.float32)
        _down_columns(products, p, i, v_ptr, v_idx, v_w, vert)
        mom = np.empty((5, W), dtype=np.float32)
        for q in range(5):
            _along_row(vert[q], mom[q], h_taps, h_lo, h_hi, h_ptr, h_idx, h_w)
        ssim = vert[0]  # free again: this row's SSIM values, summed after the (vectorised) loop
        d_mu_row, d_xx_row, d_xy_row = d_mu[p, i], d_xx[p, i], d_xy[p, i]
        for c in range(W):
            mx, my, sxx, syy, sxy = mom[0, c], mom[1, c], mom[2, c], mom[3, c], mom[4, c]
            mxy, mxx, myy = mx * my, mx * mx, my * my
            a1 = _TWO * mxy + _C1
            b1 = _TWO * (sxy - mxy) + _C2
            a2 = mxx + myy + _C1
            b2 = (sxx - mxx) + (syy - myy) + _C2
            den = a2 * b2 + eps
            s = (a1 * b1) / den
            d_mu_row[c] = (_TWO * my * (b1 - a1) - s * (_TWO * mx * (b2 - a2))) / den
            d_xx_row[c] = -s * a2 / den
            d_xy_row[c] = _TWO * a1 / den
            ssim[c] = s
        s_sum, l_sum = 0.0, 0.0
        for c in range(W):
            s_sum += ssim[c]
            l_sum += abs(x[p, i, c] - y[p, i, c])
        ssim_rows[job] = s_sum
        l1_rows[job] = l_sum


@numba.njit(cache=True, parallel=True)
def _backward(x, y, d_mu, d_xx, d_xy, v_ptr, v_idx, v_w, h_taps, h_lo, h_hi, h_ptr, h_idx, h_w, k_ssim, k_l1,
              grad):
    """grad [P, H, W] = k_ssim · d(Σ SSIM)/dx + k_l1 · sign(x - y), through the transposed window."""
    P, H, W = x.shape
    across = np.empty((3, P, H, W), dtype=np.float32)  # the derivative maps after the horizontal transpose
    for job in numba.prange(P * H):
        p, i = job // H, job % H
        _along_row(d_mu[p, i], across[0, p, i], h_taps, h_lo, h_hi, h_ptr, h_idx, h_w)
        _along_row(d_xx[p, i], across[1, p, i], h_taps, h_lo, h_hi, h_ptr, h_idx, h_w)
        _along_row(d_xy[p, i], across[2, p, i], h_taps, h_lo, h_hi, h_ptr, h_idx, h_w)
    for job in numba.prange(P * H):
        p, i = job // H, job % H
        back = np.empty((3, W), dtype=np.float32)
        _down_columns(across, p, i, v_ptr, v_idx, v_w, back)
        for c in range(W):
            a, b = x[p, i, c], y[p, i, c]
            grad[p, i, c] = k_ssim * (back[0, c] + _TWO * a * back[1, c] + b * back[2, c]) + k_l1 * np.sign(a - b)


def _planes(images: Tensor) -> Tensor:
    """[C, H, W, 3] display colours -> [C*3, H, W] planes (``kernel_arrays`` makes their rows contiguous)."""
    c, h, w, k = images.shape
    return images.permute(0, 3, 1, 2).reshape(c * k, h, w)


class _FusedPhotometric(torch.autograd.Function):
    @staticmethod
    def forward(ctx, image: Tensor, target: Tensor, ssim_lambda: float, eps: float) -> Tensor:
        x, y = kernel_arrays(_planes(image), _planes(target))
        P, H, W = x.shape
        _, _, _, v_ptr, v_idx, v_w = band(H, False)
        h_taps, h_lo, h_hi, h_ptr, h_idx, h_w = band(W, False)
        d_mu, d_xx, d_xy = (np.empty_like(x) for _ in range(3))
        ssim_rows, l1_rows = np.empty(P * H), np.empty(P * H)
        _forward(x, y, v_ptr, v_idx, v_w, h_taps, h_lo, h_hi, h_ptr, h_idx, h_w, np.float32(eps), d_mu, d_xx, d_xy,
                 ssim_rows, l1_rows)
        n = x.size
        ssim, l1 = float(np.sum(ssim_rows)) / n, float(np.sum(l1_rows)) / n  # NumPy's sum: a fixed order
        ctx.save_for_backward(*(torch.from_numpy(a) for a in (x, y, d_mu, d_xx, d_xy)))
        ctx.ssim_lambda, ctx.shape = ssim_lambda, image.shape
        return image.new_tensor((1.0 - ssim_lambda) * l1 + ssim_lambda * (1.0 - ssim))

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        x, y, d_mu, d_xx, d_xy = (t.numpy() for t in ctx.saved_tensors)
        P, H, W = x.shape
        _, _, _, v_ptr, v_idx, v_w = band(H, True)
        h_taps, h_lo, h_hi, h_ptr, h_idx, h_w = band(W, True)
        scale = float(grad_out) / x.size
        grad = np.empty_like(x)
        _backward(x, y, d_mu, d_xx, d_xy, v_ptr, v_idx, v_w, h_taps, h_lo, h_hi, h_ptr, h_idx, h_w,
                  np.float32(-ctx.ssim_lambda * scale), np.float32((1.0 - ctx.ssim_lambda) * scale), grad)
        c, h, w, k = ctx.shape
        return torch.from_numpy(grad).reshape(c, k, h, w).permute(0, 2, 3, 1), None, None, None


def photometric_fused(image: Tensor, target: Tensor, ssim_lambda: float, eps: float) -> Tensor:
    """Scalar L_color of renders ``image`` and captures ``target`` [C, H, W, 3] (gradient to ``image``).

    The pass is float32; other dtypes go through differentiable casts (no-ops for float32)."""
    return _FusedPhotometric.apply(image.float(), target, ssim_lambda, eps).to(image.dtype)


def compile_photometric_fused() -> None:
    """Compiles (or loads from numba's cache) both passes on a tiny image."""
    image = torch.full((1, 16, 16, 3), 0.5, requires_grad=True)
    photometric_fused(image, torch.full((1, 16, 16, 3), 0.4), 0.2, 1e-12).backward()
