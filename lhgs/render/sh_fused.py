"""View-dependent colours from split SH tables in one compiled pass (forward and backward).

``sh_colors(sh0, shN, degree, means, cam_centres)`` equals ``sh.sh_to_rgb`` on
``cat([sh0, shN], 1)``, without the concatenation and the [C, N, K, 3] temporaries that make
the torch form cost three times the raster at 100k Gaussians. Per Gaussian, the kernel
evaluates the bases for every camera, sums the coefficients, and in backward accumulates the
coefficient gradients and the position gradient through the normalised view direction (as
gsplat's CUDA kernel does). Parity with the torch form is tested (values and gradients).
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from torch import Tensor

from lhgs.render.sh import _C0, _C1, _C2, _C3

# Gaussians per parallel work item: the scratch arrays are allocated once per item, not per Gaussian.
CHUNK = 4096


@numba.njit(cache=True, inline="always")
def _direction(means, centres, n, c):
    """(x, y, z, |v|): the unit view direction from camera ``c`` to Gaussian ``n`` and its length
    (floored at 1e-12, as F.normalize's eps)."""
    dx, dy, dz = means[n, 0] - centres[c, 0], means[n, 1] - centres[c, 1], means[n, 2] - centres[c, 2]
    norm = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
    return dx / norm, dy / norm, dz / norm, norm


@numba.njit(cache=True, inline="always")
def _bases(x, y, z, out, grads, want_grads):
    """Fill ``out`` [16] with the bases at unit (x, y, z) and, if asked, ``grads`` [16, 3] with
    their derivatives with respect to (x, y, z)."""
    xx, yy, zz = x * x, y * y, z * z
    out[0] = _C0
    out[1], out[2], out[3] = -_C1 * y, _C1 * z, -_C1 * x
    out[4] = _C2[0] * x * y
    out[5] = _C2[1] * y * z
    out[6] = _C2[2] * (2.0 * zz - xx - yy)
    out[7] = _C2[3] * x * z
    out[8] = _C2[4] * (xx - yy)
    out[9] = _C3[0] * y * (3.0 * xx - yy)
    out[10] = _C3[1] * x * y * z
    out[11] = _C3[2] * y * (4.0 * zz - xx - yy)
    out[12] = _C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
    out[13] = _C3[4] * x * (4.0 * zz - xx - yy)
    out[14] = _C3[5] * z * (xx - yy)
    out[15] = _C3[6] * x * (xx - 3.0 * yy)
    if not want_grads:
        return
    grads[:] = 0.0
    grads[1, 1], grads[2, 2], grads[3, 0] = -_C1, _C1, -_C1
    grads[4, 0], grads[4, 1] = _C2[0] * y, _C2[0] * x
    grads[5, 1], grads[5, 2] = _C2[1] * z, _C2[1] * y
    grads[6, 0], grads[6, 1], grads[6, 2] = -2.0 * _C2[2] * x, -2.0 * _C2[2] * y, 4.0 * _C2[2] * z
    grads[7, 0], grads[7, 2] = _C2[3] * z, _C2[3] * x
    grads[8, 0], grads[8, 1] = 2.0 * _C2[4] * x, -2.0 * _C2[4] * y
    grads[9, 0], grads[9, 1] = _C3[0] * 6.0 * x * y, _C3[0] * (3.0 * xx - 3.0 * yy)
    grads[10, 0], grads[10, 1], grads[10, 2] = _C3[1] * y * z, _C3[1] * x * z, _C3[1] * x * y
    grads[11, 0], grads[11, 1], grads[11, 2] = -2.0 * _C3[2] * x * y, _C3[2] * (4.0 * zz - xx - 3.0 * yy), 8.0 * _C3[2] * y * z
    grads[12, 0], grads[12, 1], grads[12, 2] = -6.0 * _C3[3] * x * z, -6.0 * _C3[3] * y * z, _C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy)
    grads[13, 0], grads[13, 1], grads[13, 2] = _C3[4] * (4.0 * zz - 3.0 * xx - yy), -2.0 * _C3[4] * x * y, 8.0 * _C3[4] * x * z
    grads[14, 0], grads[14, 1], grads[14, 2] = 2.0 * _C3[5] * x * z, -2.0 * _C3[5] * y * z, _C3[5] * (xx - yy)
    grads[15, 0], grads[15, 1] = _C3[6] * (3.0 * xx - 3.0 * yy), -6.0 * _C3[6] * x * y


@numba.njit(cache=True, parallel=True)
def _forward(sh0, shN, n_bases, means, centres, rgb):
    N, C = means.shape[0], centres.shape[0]
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        basis = np.empty(16, dtype=np.float32)
        grads = np.empty((16, 3), dtype=np.float32)
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            for c in range(C):
                d0, d1, d2, norm = _direction(means, centres, n, c)
                _bases(d0, d1, d2, basis, grads, False)
                for ch in range(3):
                    acc = basis[0] * sh0[n, 0, ch]
                    for k in range(1, n_bases):
                        acc += basis[k] * shN[n, k - 1, ch]
                    rgb[c, n, ch] = max(acc + 0.5, 0.0)


@numba.njit(cache=True, parallel=True)
def _backward(sh0, shN, n_bases, means, centres, rgb, v_rgb, v_sh0, v_shN, v_means):
    N, C = means.shape[0], centres.shape[0]
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        basis = np.empty(16, dtype=np.float32)
        grads = np.empty((16, 3), dtype=np.float32)
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            for c in range(C):
                d0, d1, d2, norm = _direction(means, centres, n, c)
                _bases(d0, d1, d2, basis, grads, True)
                vd0 = vd1 = vd2 = 0.0
                for ch in range(3):
                    g = v_rgb[c, n, ch] if rgb[c, n, ch] > 0.0 else 0.0  # the clamp passes no gradient
                    if g == 0.0:
                        continue
                    v_sh0[n, 0, ch] += g * basis[0]
                    for k in range(1, n_bases):
                        v_shN[n, k - 1, ch] += g * basis[k]
                        coef = g * shN[n, k - 1, ch]
                        vd0 += coef * grads[k, 0]
                        vd1 += coef * grads[k, 1]
                        vd2 += coef * grads[k, 2]
                # Through d = v / |v|: dv = (I - d d^T) dd / |v|.
                dot = vd0 * d0 + vd1 * d1 + vd2 * d2
                v_means[n, 0] += (vd0 - dot * d0) / norm
                v_means[n, 1] += (vd1 - dot * d1) / norm
                v_means[n, 2] += (vd2 - dot * d2) / norm


class _ShColors(torch.autograd.Function):
    @staticmethod
    def forward(ctx, sh0, shN, means, centres, degree):
        arrays = [t.detach().float().contiguous().numpy() for t in (sh0, shN, means, centres)]
        rgb = np.empty((centres.shape[0], means.shape[0], 3), dtype=np.float32)
        _forward(*arrays[:2], (degree + 1) ** 2, *arrays[2:], rgb)
        out = torch.from_numpy(rgb)
        ctx.save_for_backward(sh0, shN, means, centres, out)
        ctx.degree = degree
        return out

    @staticmethod
    def backward(ctx, v_rgb):
        sh0, shN, means, centres, rgb = ctx.saved_tensors
        arrays = [t.detach().float().contiguous().numpy() for t in (sh0, shN, means, centres)]
        v_sh0, v_shN, v_means = np.zeros_like(arrays[0]), np.zeros_like(arrays[1]), np.zeros_like(arrays[2])
        _backward(*arrays[:2], (ctx.degree + 1) ** 2, *arrays[2:], rgb.numpy(), v_rgb.float().contiguous().numpy(),
                  v_sh0, v_shN, v_means)
        return torch.from_numpy(v_sh0), torch.from_numpy(v_shN), torch.from_numpy(v_means), None, None


def sh_colors(sh0: Tensor, shN: Tensor, degree: int, means: Tensor, cam_centres: Tensor) -> Tensor:
    """Colours [C, N, 3] of SH tables ``sh0`` [N, 1, 3] and ``shN`` [N, K - 1, 3] at degree ``degree``
    (<= 3, (degree + 1)^2 <= K) seen from ``cam_centres`` [C, 3]; Gaussians at ``means`` [N, 3] (metres)."""
    n_bases = (degree + 1) ** 2
    if not 0 <= degree <= 3 or n_bases > 1 + shN.shape[1]:
        raise ValueError(f"sh_degree = {degree} needs {n_bases} coefficients, the tables hold {1 + shN.shape[1]}")
    return _ShColors.apply(sh0, shN, means, cam_centres, degree)
