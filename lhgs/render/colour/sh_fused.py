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

from lhgs.render.colour.sh import _C0, _C1, _C2, _C3
from lhgs.render.kernel_inputs import kernel_arrays

# float32 constants keep the arithmetic in float32, as the torch form computes it.
C0, C1 = np.float32(_C0), np.float32(_C1)
C2, C3 = np.array(_C2, np.float32), np.array(_C3, np.float32)
# Gaussians per parallel work item: the scratch arrays are allocated once per item, not per Gaussian.
CHUNK = 4096


@numba.njit(cache=True, inline="always")
def _direction(means, centres, n, c):
    """(x, y, z, |v|): the unit view direction from camera ``c`` to Gaussian ``n`` and its length
    (floored at 1e-12, as F.normalize's eps)."""
    dx, dy, dz = means[n, 0] - centres[c, 0], means[n, 1] - centres[c, 1], means[n, 2] - centres[c, 2]
    norm = max(np.sqrt(dx * dx + dy * dy + dz * dz), np.float32(1e-12))
    return dx / norm, dy / norm, dz / norm, norm


@numba.njit(cache=True, inline="always")
def _bases(x, y, z, b):
    """Fill ``b`` [16] with the real SH bases of degrees 0-3 at the unit direction (x, y, z)."""
    xx, yy, zz = x * x, y * y, z * z
    b[0] = C0
    b[1], b[2], b[3] = -C1 * y, C1 * z, -C1 * x
    b[4] = C2[0] * x * y
    b[5] = C2[1] * y * z
    b[6] = C2[2] * (2.0 * zz - xx - yy)
    b[7] = C2[3] * x * z
    b[8] = C2[4] * (xx - yy)
    b[9] = C3[0] * y * (3.0 * xx - yy)
    b[10] = C3[1] * x * y * z
    b[11] = C3[2] * y * (4.0 * zz - xx - yy)
    b[12] = C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
    b[13] = C3[4] * x * (4.0 * zz - xx - yy)
    b[14] = C3[5] * z * (xx - yy)
    b[15] = C3[6] * x * (xx - 3.0 * yy)


@numba.njit(cache=True, inline="always")
def _bases_vjp(x, y, z, w, n_bases):
    """The gradient (gx, gy, gz) of sum_k w[k] * basis_k at (x, y, z), k < n_bases.

    Written out per basis, so that no [16, 3] Jacobian is filled and read back per Gaussian
    (that table made the backward three times the forward).
    """
    gx = gy = gz = np.float32(0.0)
    if n_bases > 1:
        gx -= C1 * w[3]
        gy -= C1 * w[1]
        gz += C1 * w[2]
    if n_bases > 4:
        gx += C2[0] * y * w[4] + C2[3] * z * w[7] - 2.0 * C2[2] * x * w[6] + 2.0 * C2[4] * x * w[8]
        gy += C2[0] * x * w[4] + C2[1] * z * w[5] - 2.0 * C2[2] * y * w[6] - 2.0 * C2[4] * y * w[8]
        gz += C2[1] * y * w[5] + 4.0 * C2[2] * z * w[6] + C2[3] * x * w[7]
    if n_bases > 9:
        xx, yy, zz = x * x, y * y, z * z
        gx += (6.0 * C3[0] * x * y * w[9] + C3[1] * y * z * w[10] - 2.0 * C3[2] * x * y * w[11]
               - 6.0 * C3[3] * x * z * w[12] + C3[4] * (4.0 * zz - 3.0 * xx - yy) * w[13]
               + 2.0 * C3[5] * x * z * w[14] + C3[6] * (3.0 * xx - 3.0 * yy) * w[15])
        gy += (C3[0] * (3.0 * xx - 3.0 * yy) * w[9] + C3[1] * x * z * w[10]
               + C3[2] * (4.0 * zz - xx - 3.0 * yy) * w[11] - 6.0 * C3[3] * y * z * w[12]
               - 2.0 * C3[4] * x * y * w[13] - 2.0 * C3[5] * y * z * w[14] - 6.0 * C3[6] * x * y * w[15])
        gz += (C3[1] * x * y * w[10] + 8.0 * C3[2] * y * z * w[11] + C3[3] * (6.0 * zz - 3.0 * xx - 3.0 * yy) * w[12]
               + 8.0 * C3[4] * x * z * w[13] + C3[5] * (xx - yy) * w[14])
    return gx, gy, gz


@numba.njit(cache=True, parallel=True)
def _forward(sh0, shN, n_bases, means, centres, rgb):
    N, C = means.shape[0], centres.shape[0]
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        b = np.empty(16, dtype=np.float32)
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            for c in range(C):
                d0, d1, d2, _ = _direction(means, centres, n, c)
                _bases(d0, d1, d2, b)
                for ch in range(3):
                    acc = b[0] * sh0[n, 0, ch]
                    for k in range(1, n_bases):
                        acc += b[k] * shN[n, k - 1, ch]
                    rgb[c, n, ch] = max(acc + np.float32(0.5), np.float32(0.0))


@numba.njit(cache=True, parallel=True)
def _backward(sh0, shN, n_bases, means, centres, rgb, v_rgb, v_sh0, v_shN, v_means):
    """Fills ``v_sh0``, ``v_shN`` and ``v_means`` completely (they may be uninitialised)."""
    N, C, K = means.shape[0], centres.shape[0], shN.shape[1]
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        b = np.empty(16, dtype=np.float32)
        w = np.empty(16, dtype=np.float32)  # d loss / d basis_k, summed over channels
        acc = np.empty((16, 3), dtype=np.float32)  # this Gaussian's coefficient gradients
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            acc[:] = 0.0
            vm0 = vm1 = vm2 = np.float32(0.0)
            for c in range(C):
                g = (v_rgb[c, n, 0] if rgb[c, n, 0] > 0.0 else np.float32(0.0),  # the clamp passes no gradient
                     v_rgb[c, n, 1] if rgb[c, n, 1] > 0.0 else np.float32(0.0),
                     v_rgb[c, n, 2] if rgb[c, n, 2] > 0.0 else np.float32(0.0))
                if g[0] == 0.0 and g[1] == 0.0 and g[2] == 0.0:
                    continue
                d0, d1, d2, norm = _direction(means, centres, n, c)
                _bases(d0, d1, d2, b)
                for k in range(n_bases):
                    for ch in range(3):
                        acc[k, ch] += g[ch] * b[k]
                for k in range(1, n_bases):
                    w[k] = g[0] * shN[n, k - 1, 0] + g[1] * shN[n, k - 1, 1] + g[2] * shN[n, k - 1, 2]
                vd0, vd1, vd2 = _bases_vjp(d0, d1, d2, w, n_bases)
                # Through d = v / |v|: dv = (I - d d^T) dd / |v|.
                dot = vd0 * d0 + vd1 * d1 + vd2 * d2
                vm0 += (vd0 - dot * d0) / norm
                vm1 += (vd1 - dot * d1) / norm
                vm2 += (vd2 - dot * d2) / norm
            for ch in range(3):
                v_sh0[n, 0, ch] = acc[0, ch]
                for k in range(1, K + 1):
                    v_shN[n, k - 1, ch] = acc[k, ch] if k < n_bases else np.float32(0.0)
            v_means[n, 0], v_means[n, 1], v_means[n, 2] = vm0, vm1, vm2


class _ShColors(torch.autograd.Function):
    @staticmethod
    def forward(ctx, sh0, shN, means, centres, degree):
        arrays = kernel_arrays(sh0, shN, means, centres)
        rgb = np.empty((centres.shape[0], means.shape[0], 3), dtype=np.float32)
        _forward(*arrays[:2], (degree + 1) ** 2, *arrays[2:], rgb)
        out = torch.from_numpy(rgb)
        ctx.save_for_backward(sh0, shN, means, centres, out)
        ctx.degree = degree
        return out

    @staticmethod
    def backward(ctx, v_rgb):
        sh0, shN, means, centres, rgb = ctx.saved_tensors
        arrays = kernel_arrays(sh0, shN, means, centres)
        v_sh0, v_shN, v_means = (np.empty_like(a) for a in arrays[:3])
        _backward(*arrays[:2], (ctx.degree + 1) ** 2, *arrays[2:], rgb.numpy(), *kernel_arrays(v_rgb),
                  v_sh0, v_shN, v_means)
        return torch.from_numpy(v_sh0), torch.from_numpy(v_shN), torch.from_numpy(v_means), None, None


def sh_colors(sh0: Tensor, shN: Tensor, degree: int, means: Tensor, cam_centres: Tensor) -> Tensor:
    """Colours [C, N, 3] of SH tables ``sh0`` [N, 1, 3] and ``shN`` [N, K - 1, 3] at degree ``degree``
    (<= 3, (degree + 1)^2 <= K) seen from ``cam_centres`` [C, 3]; Gaussians at ``means`` [N, 3] (metres)."""
    n_bases = (degree + 1) ** 2
    if not 0 <= degree <= 3 or n_bases > 1 + shN.shape[1]:
        raise ValueError(f"sh_degree = {degree} needs {n_bases} coefficients, the tables hold {1 + shN.shape[1]}")
    # The camera centres get no gradient (a colour's pull on the pose through its view direction
    # is left out); detached, a frozen model's colours need no backward at all (test-time refinement).
    return _ShColors.apply(sh0, shN, means, cam_centres.detach(), degree)
