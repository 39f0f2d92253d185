"""The compiled CPU pinhole projection: ``project_pinhole_cpu``, a drop-in for the torch one.

Same outputs and numerics as ``world_to_camera`` + ``project_pinhole`` on the covariance of
``quat_to_rotmat`` / ``covariance_3d`` (gsplat 1.5.3's fused projection), computed per
(camera, Gaussian) in one C++/OpenMP pass (``csrc/projection_*.cpp``) instead of torch's
batched [N, 3, 3] products. The backward pass is hand-derived C++ too; this module is the
autograd wrapper. Intrinsics get no gradient: ``rasterize`` keeps the torch projection when
``Ks`` requires one.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.render.camera.footprint import Projected
from lhgs.render.cpu import extension
from lhgs.render.kernel_inputs import kernel_tensors

DTYPES = (torch.float32, torch.float64)


def project_pinhole_cpu(
    means: Tensor,  # [N, 3] world, metres
    quats: Tensor,  # [N, 4] (w, x, y, z), need not be unit
    scales: Tensor,  # [N, 3] activated, metres
    opacities: Tensor,  # [N] in [0, 1]
    viewmats: Tensor,  # [C, 4, 4] world-to-camera, OpenCV axes
    Ks: Tensor,  # [C, 3, 3] pixels
    width: int,
    height: int,
    near_plane: float,  # metres
    far_plane: float,  # metres
    eps2d: float,  # pixels^2
    antialiased: bool,
) -> Projected:
    """Pinhole means2d, conics, z-depths, radii and (compensated) opacities, all [C, N, ...].

    Computed in the dtype of ``means`` (float32 or float64); the other tensors are cast to it.
    """
    _check_inputs(means, quats, scales, opacities, viewmats, Ks)
    settings = (width, height, float(near_plane), float(far_plane), float(eps2d), bool(antialiased))
    means2d, conics, depths, radii, opac = _ProjectPinholeCPU.apply(
        means, quats, scales, opacities, viewmats, Ks, settings
    )
    return Projected(means2d=means2d, conics=conics, depths=depths, radii=radii, opacities=opac)


class _ProjectPinholeCPU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, quats, scales, opacities, viewmats, Ks, settings):
        inputs = kernel_tensors(means, quats, scales, opacities, viewmats, Ks, dtype=means.dtype)
        means2d, conics, depths, radii, opac, comps = extension.load().project_fwd(*inputs, *settings)
        ctx.save_for_backward(*inputs, radii, comps)
        ctx.settings = settings
        ctx.mark_non_differentiable(radii)
        return means2d, conics, depths, radii, opac

    @staticmethod
    def backward(ctx, v_means2d, v_conics, v_depths, v_radii, v_opacities):
        *inputs, radii, comps = ctx.saved_tensors
        grads = kernel_tensors(v_means2d, v_conics, v_depths, v_opacities, dtype=inputs[0].dtype)
        viewmats_grad = ctx.needs_input_grad[4]
        v_means, v_quats, v_scales, v_opac, v_viewmats = extension.load().project_bwd(
            *inputs, radii, comps, *grads, *ctx.settings, viewmats_grad
        )
        return v_means, v_quats, v_scales, v_opac, v_viewmats if viewmats_grad else None, None, None


def _check_inputs(means: Tensor, quats: Tensor, scales: Tensor, opacities: Tensor, viewmats: Tensor,
                  Ks: Tensor) -> None:
    """Shape, dtype and device checks with messages that name the argument and its value."""
    if means.dim() != 2 or means.shape[1] != 3:
        raise ValueError(f"project_pinhole_cpu: means must be [N, 3], got shape {tuple(means.shape)}")
    if viewmats.dim() != 3 or viewmats.shape[1:] != (4, 4):
        raise ValueError(f"project_pinhole_cpu: viewmats must be [C, 4, 4], got shape {tuple(viewmats.shape)}")
    N, C = means.shape[0], viewmats.shape[0]
    expected = {"quats": (quats, (N, 4)), "scales": (scales, (N, 3)), "opacities": (opacities, (N,)),
                "Ks": (Ks, (C, 3, 3))}
    for name, (tensor, shape) in expected.items():
        if tuple(tensor.shape) != shape:
            raise ValueError(f"project_pinhole_cpu: {name} must have shape {shape}, got {tuple(tensor.shape)}")
    if means.dtype not in DTYPES:
        raise ValueError(f"project_pinhole_cpu: means is {means.dtype}, the CPU kernel needs float32 or float64")
    for name, tensor in {"means": means, "viewmats": viewmats, **{k: v for k, (v, _) in expected.items()}}.items():
        if tensor.device.type != "cpu":
            raise ValueError(f"project_pinhole_cpu: {name} is on {tensor.device}, the CPU kernel needs cpu")
