"""Camera-frame Gaussian normals in one compiled pass (forward and backward).

``camera_normals_fused(quats, scales, means, viewmats)`` equals
``normals.camera_normals(quat_to_rotmat(quats), scales, means, viewmats)``: the axis of each
Gaussian's smallest scale, flipped to face the camera, rotated into the camera frame. The torch
form builds every [N, 3, 3] rotation and a dozen [C, N, 3] temporaries, forward and backward,
which at 50k Gaussians cost about as much as the raster itself.

Gradients reach the quaternions (through the chosen rotation column and the normalisation) and
the cameras' rotations (pose refinement learns through them). The choice of axis and the flip
are piecewise constant, so scales and means get none, as in the torch form.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from torch import Tensor

from lhgs.render.colour.normals import camera_centres
from lhgs.render.kernel_inputs import kernel_arrays

# Gaussians per parallel work item.
CHUNK = 4096


@numba.njit(cache=True, inline="always")
def _unit(quats, n):
    """Normalised (w, x, y, z) of quaternion ``n`` and its length (floored at 1e-12, as F.normalize)."""
    w, x, y, z = quats[n, 0], quats[n, 1], quats[n, 2], quats[n, 3]
    norm = max(np.sqrt(w * w + x * x + y * y + z * z), np.float32(1e-12))
    return w / norm, x / norm, y / norm, z / norm, norm


@numba.njit(cache=True, inline="always")
def _shortest(scales, n):
    """Index of the smallest scale; ties pick the first axis, as torch.argmin."""
    j = 0
    if scales[n, 1] < scales[n, j]:
        j = 1
    if scales[n, 2] < scales[n, j]:
        j = 2
    return j


@numba.njit(cache=True, inline="always")
def _column(w, x, y, z, j):
    """Column ``j`` of the rotation matrix of the unit quaternion (w, x, y, z)."""
    if j == 0:
        return 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)
    if j == 1:
        return 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)
    return 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)


@numba.njit(cache=True, inline="always")
def _column_vjp(w, x, y, z, j, a0, a1, a2):
    """d(a · column_j) / d(w, x, y, z) for a fixed vector a."""
    if j == 0:
        return (2.0 * (z * a1 - y * a2), 2.0 * (y * a1 + z * a2),
                2.0 * (-2.0 * y * a0 + x * a1 - w * a2), 2.0 * (-2.0 * z * a0 + w * a1 + x * a2))
    if j == 1:
        return (2.0 * (-z * a0 + x * a2), 2.0 * (y * a0 - 2.0 * x * a1 + w * a2),
                2.0 * (x * a0 + z * a2), 2.0 * (-w * a0 - 2.0 * z * a1 + y * a2))
    return (2.0 * (y * a0 - x * a1), 2.0 * (z * a0 - w * a1 - 2.0 * x * a2),
            2.0 * (w * a0 + z * a1 - 2.0 * y * a2), 2.0 * (x * a0 + y * a1))


@numba.njit(cache=True, inline="always")
def _facing_sign(means, centres, n, c, a0, a1, a2):
    """+1 if the world axis (a0, a1, a2) points towards camera ``c``, else -1 (0 counts as facing)."""
    facing = ((centres[c, 0] - means[n, 0]) * a0 + (centres[c, 1] - means[n, 1]) * a1
              + (centres[c, 2] - means[n, 2]) * a2)
    return np.float32(-1.0) if facing < 0.0 else np.float32(1.0)


@numba.njit(cache=True, inline="always")
def _axis(quats, scales, n):
    """World-frame axis (a0, a1, a2) of Gaussian ``n``'s smallest scale, before the facing flip."""
    w, x, y, z, _ = _unit(quats, n)
    return _column(w, x, y, z, _shortest(scales, n))


@numba.njit(cache=True, parallel=True)
def _forward(quats, scales, means, rotations, centres, out):
    N, C = means.shape[0], centres.shape[0]
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            a0, a1, a2 = _axis(quats, scales, n)
            for c in range(C):
                s = _facing_sign(means, centres, n, c, a0, a1, a2)
                for i in range(3):
                    out[c, n, i] = s * (rotations[c, i, 0] * a0 + rotations[c, i, 1] * a1 + rotations[c, i, 2] * a2)


@numba.njit(cache=True, parallel=True)
def _backward(quats, scales, means, rotations, centres, v_out, v_quats, partial):
    """One pass for both gradients. Fills ``v_quats`` [N, 4] completely if it has N rows (else
    skips them) and ``partial`` [chunks, C, 3, 3] (zeros in) with each chunk's sum over its
    Gaussians of v_out ⊗ (signed world axis), if it has C cameras (else skips them).

    Each chunk sums into its own slot and the caller adds the slots in chunk order, so the
    rotations' gradient does not depend on the thread count. One pass instead of one per
    gradient: the axis and facing sign of each Gaussian are computed once.
    """
    N, C = means.shape[0], centres.shape[0]
    want_quats, want_rotations = v_quats.shape[0] == N, partial.shape[1] == C
    for chunk in numba.prange((N + CHUNK - 1) // CHUNK):
        acc = partial[chunk] if want_rotations else partial[0]
        for n in range(chunk * CHUNK, min(N, (chunk + 1) * CHUNK)):
            w, x, y, z, norm = _unit(quats, n)
            j = _shortest(scales, n)
            a0, a1, a2 = _column(w, x, y, z, j)
            g0 = g1 = g2 = np.float32(0.0)  # d loss / d world axis
            for c in range(C):
                s = _facing_sign(means, centres, n, c, a0, a1, a2)
                for i in range(3):
                    v = s * v_out[c, n, i]
                    g0 += rotations[c, i, 0] * v
                    g1 += rotations[c, i, 1] * v
                    g2 += rotations[c, i, 2] * v
                    if want_rotations:
                        acc[c, i, 0] += v * a0
                        acc[c, i, 1] += v * a1
                        acc[c, i, 2] += v * a2
            if want_quats:
                vw, vx, vy, vz = _column_vjp(w, x, y, z, j, g0, g1, g2)
                # Through q / |q|: dq = (I - q q^T) dq̂ / |q|.
                dot = vw * w + vx * x + vy * y + vz * z
                v_quats[n, 0] = (vw - dot * w) / norm
                v_quats[n, 1] = (vx - dot * x) / norm
                v_quats[n, 2] = (vy - dot * y) / norm
                v_quats[n, 3] = (vz - dot * z) / norm


class _CameraNormals(torch.autograd.Function):
    @staticmethod
    def forward(ctx, quats, scales, means, viewmats):
        rotations, centres = viewmats[:, :3, :3], camera_centres(viewmats)
        out = np.empty((viewmats.shape[0], means.shape[0], 3), dtype=np.float32)
        _forward(*kernel_arrays(quats, scales, means, rotations, centres), out)
        ctx.save_for_backward(quats, scales, means, viewmats)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, v_out):
        quats, scales, means, viewmats = ctx.saved_tensors
        q, s, m, rotations, centres, v = kernel_arrays(quats, scales, means, viewmats[:, :3, :3],
                                                       camera_centres(viewmats), v_out)
        n, cams = len(m), len(rotations)
        v_quats = np.empty((n if ctx.needs_input_grad[0] else 0, 4), dtype=np.float32)
        chunks = (n + CHUNK - 1) // CHUNK
        partial = np.zeros((chunks, cams, 3, 3) if ctx.needs_input_grad[3] else (1, 0, 3, 3), dtype=np.float32)
        _backward(q, s, m, rotations, centres, v, v_quats, partial)
        v_viewmats = None
        if ctx.needs_input_grad[3]:
            v_rotations = np.zeros_like(rotations)
            for chunk in range(chunks):
                v_rotations += partial[chunk]
            v_viewmats = torch.zeros_like(viewmats)
            v_viewmats[:, :3, :3] = torch.from_numpy(v_rotations)
        return torch.from_numpy(v_quats) if ctx.needs_input_grad[0] else None, None, None, v_viewmats


def camera_normals_fused(
    quats: Tensor,  # [N, 4] (w, x, y, z), need not be unit
    scales: Tensor,  # [N, 3] metres
    means: Tensor,  # [N, 3] world, metres
    viewmats: Tensor,  # [C, 4, 4] world-to-camera
) -> Tensor:
    """Unit normals [C, N, 3] in each camera's frame, facing that camera (see the module docstring)."""
    return _CameraNormals.apply(quats, scales, means, viewmats)
