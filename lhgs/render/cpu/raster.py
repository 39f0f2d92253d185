"""The compiled CPU tile rasterizer: ``rasterize_to_pixels_cpu``, a drop-in for the twin.

Same contract and numerics as ``lhgs.render.raster_torch.rasterize_to_pixels_torch``
(gsplat 1.5.3's ``rasterize_to_pixels``): alpha compositing of the depth-sorted Gaussians
binned to each tile, front to back. The forward and the hand-written backward are C++
(``csrc/``); this module is their autograd wrapper and the input checks.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.render.cpu import extension
from lhgs.render.kernel_inputs import kernel_tensors

# Pixels per SIMD block in the kernel (kLanes in csrc/raster_common.h); tiles are whole blocks.
LANES = 8


def rasterize_to_pixels_cpu(
    means2d: Tensor,  # [C, N, 2] pixels
    conics: Tensor,  # [C, N, 3] inverse 2D covariance (a, b, c), 1/pixels^2
    colors: Tensor,  # [C, N, D] any features
    opacities: Tensor,  # [C, N] in [0, 1]
    image_width: int,
    image_height: int,
    tile_size: int,
    isect_offsets: Tensor,  # [C, TH, TW] int32
    flatten_ids: Tensor,  # [M] int32 into the flattened [C * N]
    backgrounds: Tensor | None = None,  # [C, D]
    absgrad: bool = False,
) -> tuple[Tensor, Tensor]:
    """Alpha-composite the binned Gaussians: (render_colors [C, H, W, D], render_alphas [C, H, W, 1]).

    With ``absgrad=True`` the backward pass also stores ``means2d.absgrad`` [C, N, 2], the
    sum over pixels of |dL/dmeans2d| per component (AbsGS, as gsplat).
    """
    _check_inputs(means2d, conics, colors, opacities, image_width, image_height, tile_size, isect_offsets,
                  flatten_ids, backgrounds)
    return _RasterizeToPixelsCPU.apply(
        means2d, conics, colors, opacities, backgrounds, image_width, image_height, tile_size,
        isect_offsets, flatten_ids, absgrad,
    )


def count_reference_evaluations(
    means2d: Tensor, conics: Tensor, colors: Tensor, opacities: Tensor, image_width: int, image_height: int,
    tile_size: int, isect_offsets: Tensor, flatten_ids: Tensor,
) -> Tensor:
    """(Gaussian, pixel) pairs [C] int64 that a per-pixel front-to-back loop evaluates.

    That loop visits every Gaussian of its tile in order until the pixel stops (counting
    the Gaussian that stops it): the work measure of the benchmark's throughput figures.
    """
    _check_inputs(means2d, conics, colors, opacities, image_width, image_height, tile_size, isect_offsets,
                  flatten_ids, None)
    with torch.no_grad():
        outputs = extension.load().rasterize_fwd(
            *kernel_tensors(means2d, conics, colors, opacities), None, image_width, image_height, tile_size,
            isect_offsets.contiguous(), flatten_ids.contiguous(), True,
        )
    return outputs[4]


class _RasterizeToPixelsCPU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, colors, opacities, backgrounds, width, height, tile_size, offsets,
                flatten_ids, absgrad):
        tensors = kernel_tensors(means2d, conics, colors, opacities)
        bg = None if backgrounds is None else kernel_tensors(backgrounds)[0]
        offsets, flatten_ids = offsets.contiguous(), flatten_ids.contiguous()
        render_colors, render_alphas, transmittance, last_ids, _ = extension.load().rasterize_fwd(
            *tensors, bg, width, height, tile_size, offsets, flatten_ids, False
        )
        ctx.save_for_backward(*tensors, offsets, flatten_ids, transmittance, last_ids)
        ctx.background = bg
        ctx.means2d = means2d if absgrad else None  # receives .absgrad in backward
        ctx.geometry = (width, height, tile_size)
        ctx.absgrad = absgrad
        return render_colors, render_alphas

    @staticmethod
    def backward(ctx, v_render_colors, v_render_alphas):
        *tensors, offsets, flatten_ids, transmittance, last_ids = ctx.saved_tensors
        v_means2d, v_conics, v_colors, v_opacities, v_abs = extension.load().rasterize_bwd(
            *tensors, ctx.background, *ctx.geometry, offsets, flatten_ids, transmittance, last_ids,
            *kernel_tensors(v_render_colors, v_render_alphas), ctx.absgrad,
        )
        if ctx.absgrad:
            ctx.means2d.absgrad = v_abs
        v_backgrounds = None
        if ctx.needs_input_grad[4]:
            v_backgrounds = (v_render_colors * transmittance[..., None]).sum(dim=(1, 2))  # [C, D]
        return v_means2d, v_conics, v_colors, v_opacities, v_backgrounds, None, None, None, None, None, None


def _check_inputs(
    means2d: Tensor, conics: Tensor, colors: Tensor, opacities: Tensor, width: int, height: int, tile_size: int,
    isect_offsets: Tensor, flatten_ids: Tensor, backgrounds: Tensor | None,
) -> None:
    """Shape, dtype and device checks with messages that name the argument and its value."""
    if colors.dim() != 3:
        raise ValueError(f"rasterize_to_pixels_cpu: colors must be [C, N, D], got shape {tuple(colors.shape)}")
    C, N, D = colors.shape
    expected = {"means2d": (means2d, (C, N, 2)), "conics": (conics, (C, N, 3)), "opacities": (opacities, (C, N))}
    if backgrounds is not None:
        expected["backgrounds"] = (backgrounds, (C, D))
    for name, (tensor, shape) in expected.items():
        if tuple(tensor.shape) != shape:
            raise ValueError(f"rasterize_to_pixels_cpu: {name} must have shape {shape}, got {tuple(tensor.shape)}")
    for name, tensor in {**{k: v for k, (v, _) in expected.items()}, "colors": colors,
                         "isect_offsets": isect_offsets, "flatten_ids": flatten_ids}.items():
        if tensor.device.type != "cpu":
            raise ValueError(f"rasterize_to_pixels_cpu: {name} is on {tensor.device}, the CPU kernel needs cpu")
    if tile_size <= 0 or tile_size % LANES:
        raise ValueError(f"rasterize_to_pixels_cpu: tile_size = {tile_size}: the kernel's row blocks need a "
                         f"positive multiple of {LANES} pixels")
    tile_width, tile_height = -(-width // tile_size), -(-height // tile_size)
    if isect_offsets.dtype != torch.int32 or tuple(isect_offsets.shape) != (C, tile_height, tile_width):
        raise ValueError(
            f"rasterize_to_pixels_cpu: isect_offsets must be int32 [{C}, {tile_height}, {tile_width}] for a "
            f"{width}x{height} image in {tile_size}-pixel tiles, got {isect_offsets.dtype} {tuple(isect_offsets.shape)}"
        )
    if flatten_ids.dtype != torch.int32 or flatten_ids.dim() != 1:
        raise ValueError(f"rasterize_to_pixels_cpu: flatten_ids must be int32 [M], got {flatten_ids.dtype} "
                         f"{tuple(flatten_ids.shape)}")
