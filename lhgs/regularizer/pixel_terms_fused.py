"""The pixel terms on rendered normal and depth maps, each in one compiled pass forward and backward.

``normal_cos``, ``normal_smooth`` and ``depth_normal`` in their torch form build each map's
differences, masks, products and masked means as separate ops (some 40 a term, forward and
backward, on 160x120 maps: dispatch and allocation, not arithmetic). Here each term is two
parallel passes over the image rows: the forward sums every row's terms and counts its pixels or
pairs; the backward, which needs the counts, writes each pixel's gradient from the pairs it is
part of. The masks (coverage, a prior's estimate) are boolean maps computed in torch, so no
gradient flows through them, as in the torch form.

Each row's sums are float64 and the rows are added in order, so the result is the same at any
thread count; it is not the torch form's bits (another summation order, ~1e-7 relative), which
makes the pass a named option of each term (``fused``). The passes are float32; other dtypes go
through differentiable casts.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from torch import Tensor

from lhgs.render.kernel_inputs import kernel_arrays

_ONE = np.float32(1.0)


def _mean(row_sums: np.ndarray, row_counts: np.ndarray) -> tuple[float, int]:
    """Sum of the rows' sums in row order over the pairs counted (1 at least, as ``masked_mean``)."""
    count = int(row_counts.sum())
    return float(np.sum(row_sums)) / max(count, 1), count


# normal_cos: mean of 1 - cos(rendered, prior) over ``mask``.

@numba.njit(cache=True, parallel=True)
def _cos_forward(rendered, prior, mask, eps, sums, counts):
    C, H, W, _ = rendered.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        total, n = 0.0, 0
        for j in range(W):
            if mask[c, i, j]:
                r, p = rendered[c, i, j], prior[c, i, j]
                length = max(np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
                             * np.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]), eps)
                total += _ONE - (r[0] * p[0] + r[1] * p[1] + r[2] * p[2]) / length
                n += 1
        sums[job], counts[job] = total, n


@numba.njit(cache=True, parallel=True)
def _cos_backward(rendered, prior, mask, eps, k, grad):
    """grad [C, H, W, 3] = k · d(1 - cos)/d rendered on ``mask``, 0 elsewhere."""
    C, H, W, _ = rendered.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        for j in range(W):
            for a in range(3):
                grad[c, i, j, a] = 0.0
            if not mask[c, i, j]:
                continue
            r, p = rendered[c, i, j], prior[c, i, j]
            nr = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
            np_ = np.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
            raw = nr * np_
            length = max(raw, eps)
            dot = r[0] * p[0] + r[1] * p[1] + r[2] * p[2]
            # Through the length only where it is not clamped, and where the render's norm has a
            # derivative (torch's norm gives 0 at the origin).
            radial = (dot / length) * (np_ / length) / nr if raw > eps and nr > 0 else np.float32(0.0)
            for a in range(3):
                grad[c, i, j, a] = -k * (p[a] / length - radial * r[a])


# normal_smooth: L1 of forward differences over pairs of covered pixels, x and y averaged apart.

@numba.njit(cache=True, parallel=True)
def _smooth_forward(normals, covered, sums, counts):
    """sums / counts [2, C*H]: row 0 the x pairs, row 1 the y pairs (pairs starting on that row)."""
    C, H, W, _ = normals.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        sx, nx, sy, ny = 0.0, 0, 0.0, 0
        for j in range(W - 1):
            if covered[c, i, j] and covered[c, i, j + 1]:
                a, b = normals[c, i, j], normals[c, i, j + 1]
                sx += abs(b[0] - a[0]) + abs(b[1] - a[1]) + abs(b[2] - a[2])
                nx += 1
        if i + 1 < H:
            for j in range(W):
                if covered[c, i, j] and covered[c, i + 1, j]:
                    a, b = normals[c, i, j], normals[c, i + 1, j]
                    sy += abs(b[0] - a[0]) + abs(b[1] - a[1]) + abs(b[2] - a[2])
                    ny += 1
        sums[0, job], counts[0, job], sums[1, job], counts[1, job] = sx, nx, sy, ny


@numba.njit(cache=True, parallel=True)
def _smooth_backward(normals, covered, kx, ky, grad):
    C, H, W, _ = normals.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        for j in range(W):
            here = normals[c, i, j]
            for a in range(3):
                g = np.float32(0.0)
                if covered[c, i, j]:
                    if j > 0 and covered[c, i, j - 1]:
                        g += kx * np.sign(here[a] - normals[c, i, j - 1, a])
                    if j + 1 < W and covered[c, i, j + 1]:
                        g -= kx * np.sign(normals[c, i, j + 1, a] - here[a])
                    if i > 0 and covered[c, i - 1, j]:
                        g += ky * np.sign(here[a] - normals[c, i - 1, j, a])
                    if i + 1 < H and covered[c, i + 1, j]:
                        g -= ky * np.sign(normals[c, i + 1, j, a] - here[a])
                grad[c, i, j, a] = g


# depth_normal: |(P(next) - P(here)) · N(here)| over pairs, P = depth · ray, x and y averaged apart.

@numba.njit(cache=True, inline="always")
def _offset(depth, rays, normals, c, i, j, i2, j2):
    """(P(i2, j2) - P(i, j)) · N(i, j) of camera c."""
    d0, d1 = depth[c, i, j, 0], depth[c, i2, j2, 0]
    total = np.float32(0.0)
    for a in range(3):
        total += (d1 * rays[c, i2, j2, a] - d0 * rays[c, i, j, a]) * normals[c, i, j, a]
    return total


@numba.njit(cache=True, parallel=True)
def _d2n_forward(depth, rays, normals, pair_ok, sums, counts):
    """pair_ok [C, H, W]: the pixel may start a pair (covered, with a normal); its partner must be covered."""
    C, H, W, _ = rays.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        sx, nx, sy, ny = 0.0, 0, 0.0, 0
        for j in range(W):
            if not pair_ok[c, i, j, 0]:
                continue
            if j + 1 < W and pair_ok[c, i, j + 1, 1]:
                sx += abs(_offset(depth, rays, normals, c, i, j, i, j + 1))
                nx += 1
            if i + 1 < H and pair_ok[c, i + 1, j, 1]:
                sy += abs(_offset(depth, rays, normals, c, i, j, i + 1, j))
                ny += 1
        sums[0, job], counts[0, job], sums[1, job], counts[1, job] = sx, nx, sy, ny


@numba.njit(cache=True, parallel=True)
def _d2n_backward(depth, rays, normals, pair_ok, kx, ky, grad_depth, grad_normals, want_normals):
    C, H, W, _ = rays.shape
    for job in numba.prange(C * H):
        c, i = job // H, job % H
        for j in range(W):
            g = np.float32(0.0)
            gn0, gn1, gn2 = np.float32(0.0), np.float32(0.0), np.float32(0.0)
            # Pairs this pixel starts: P(here) enters with a minus, N(here) with the difference.
            for di, dj, k in ((0, 1, kx), (1, 0, ky)):
                i2, j2 = i + di, j + dj
                if pair_ok[c, i, j, 0] and i2 < H and j2 < W and pair_ok[c, i2, j2, 1]:
                    s = k * np.sign(_offset(depth, rays, normals, c, i, j, i2, j2))
                    g -= s * (rays[c, i, j, 0] * normals[c, i, j, 0] + rays[c, i, j, 1] * normals[c, i, j, 1]
                              + rays[c, i, j, 2] * normals[c, i, j, 2])
                    if want_normals:
                        d0, d1 = depth[c, i, j, 0], depth[c, i2, j2, 0]
                        gn0 += s * (d1 * rays[c, i2, j2, 0] - d0 * rays[c, i, j, 0])
                        gn1 += s * (d1 * rays[c, i2, j2, 1] - d0 * rays[c, i, j, 1])
                        gn2 += s * (d1 * rays[c, i2, j2, 2] - d0 * rays[c, i, j, 2])
            # Pairs that end here: P(here) enters with a plus, against the start's normal.
            for di, dj, k in ((0, 1, kx), (1, 0, ky)):
                i0, j0 = i - di, j - dj
                if i0 >= 0 and j0 >= 0 and pair_ok[c, i0, j0, 0] and pair_ok[c, i, j, 1]:
                    s = k * np.sign(_offset(depth, rays, normals, c, i0, j0, i, j))
                    g += s * (rays[c, i, j, 0] * normals[c, i0, j0, 0] + rays[c, i, j, 1] * normals[c, i0, j0, 1]
                              + rays[c, i, j, 2] * normals[c, i0, j0, 2])
            grad_depth[c, i, j, 0] = g
            if want_normals:
                grad_normals[c, i, j, 0], grad_normals[c, i, j, 1], grad_normals[c, i, j, 2] = gn0, gn1, gn2


class _NormalCos(torch.autograd.Function):
    @staticmethod
    def forward(ctx, rendered: Tensor, prior: Tensor, mask: Tensor, eps: float) -> Tensor:
        r, p = kernel_arrays(rendered, prior)
        m = mask.contiguous().numpy()
        C, H = r.shape[:2]
        sums, counts = np.empty(C * H), np.empty(C * H, dtype=np.int64)
        _cos_forward(r, p, m, np.float32(eps), sums, counts)
        value, ctx.count = _mean(sums, counts)
        ctx.arrays, ctx.eps = (r, p, m), eps
        return rendered.new_tensor(value)

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        r, p, m = ctx.arrays
        grad = np.empty_like(r)
        _cos_backward(r, p, m, np.float32(ctx.eps), np.float32(float(grad_out) / max(ctx.count, 1)), grad)
        return torch.from_numpy(grad), None, None, None


class _NormalSmooth(torch.autograd.Function):
    @staticmethod
    def forward(ctx, normals: Tensor, covered: Tensor) -> Tensor:
        (n,) = kernel_arrays(normals)
        m = covered.contiguous().numpy()
        C, H = n.shape[:2]
        sums, counts = np.empty((2, C * H)), np.empty((2, C * H), dtype=np.int64)
        _smooth_forward(n, m, sums, counts)
        (vx, ctx.nx), (vy, ctx.ny) = _mean(sums[0], counts[0]), _mean(sums[1], counts[1])
        ctx.arrays = (n, m)
        return normals.new_tensor(vx + vy)

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        n, m = ctx.arrays
        grad, g = np.empty_like(n), float(grad_out)
        _smooth_backward(n, m, np.float32(g / max(ctx.nx, 1)), np.float32(g / max(ctx.ny, 1)), grad)
        return torch.from_numpy(grad), None


class _DepthNormal(torch.autograd.Function):
    @staticmethod
    def forward(ctx, depth: Tensor, rays: Tensor, normals: Tensor, pair_ok: Tensor) -> Tensor:
        d, r, n = kernel_arrays(depth, rays, normals)
        ok = pair_ok.contiguous().numpy()
        C, H = r.shape[:2]
        sums, counts = np.empty((2, C * H)), np.empty((2, C * H), dtype=np.int64)
        _d2n_forward(d, r, n, ok, sums, counts)
        (vx, ctx.nx), (vy, ctx.ny) = _mean(sums[0], counts[0]), _mean(sums[1], counts[1])
        ctx.arrays = (d, r, n, ok)
        return depth.new_tensor(vx + vy)

    @staticmethod
    def backward(ctx, grad_out: Tensor):
        d, r, n, ok = ctx.arrays
        want_normals = ctx.needs_input_grad[2]
        grad_depth = np.empty_like(d)
        grad_normals = np.empty_like(n) if want_normals else np.empty((1, 1, 1, 3), dtype=np.float32)
        g = float(grad_out)
        _d2n_backward(d, r, n, ok, np.float32(g / max(ctx.nx, 1)), np.float32(g / max(ctx.ny, 1)), grad_depth,
                      grad_normals, want_normals)
        return torch.from_numpy(grad_depth), None, torch.from_numpy(grad_normals) if want_normals else None, None


def normal_cos_fused(rendered: Tensor, prior: Tensor, mask: Tensor, eps: float) -> Tensor:
    """Mean of 1 - cos over ``mask`` [C, H, W] of normal maps [C, H, W, 3] (gradient to ``rendered``)."""
    return _NormalCos.apply(rendered.float(), prior, mask, eps).to(rendered.dtype)


def normal_smooth_fused(normals: Tensor, covered: Tensor) -> Tensor:
    """L_smooth of a normal map [C, H, W, 3] over pairs of ``covered`` [C, H, W] pixels."""
    return _NormalSmooth.apply(normals.float(), covered).to(normals.dtype)


def depth_normal_fused(depth: Tensor, rays: Tensor, normals: Tensor, covered: Tensor, has_normal: Tensor) -> Tensor:
    """L_d2n of z-depth [C, H, W, 1] along camera rays [C, H, W, 3] (z = 1) against normals
    [C, H, W, 3]; a pair counts where both pixels are ``covered`` and its start ``has_normal``."""
    pair_ok = torch.stack([covered & has_normal, covered], dim=-1)  # [C, H, W, 2]: may start / may end a pair
    return _DepthNormal.apply(depth.float(), rays, normals.float(), pair_ok).to(depth.dtype)


def compile_pixel_terms_fused() -> None:
    """Compiles (or loads from numba's cache) every pass on a tiny map."""
    maps = torch.full((1, 4, 4, 3), 0.5, requires_grad=True)
    depth = torch.full((1, 4, 4, 1), 2.0, requires_grad=True)
    mask = torch.ones(1, 4, 4, dtype=torch.bool)
    total = (normal_cos_fused(maps, maps.detach() + 0.1, mask, 1e-8) + normal_smooth_fused(maps, mask)
             + depth_normal_fused(depth, maps.detach(), maps, mask, mask))
    total.backward()
