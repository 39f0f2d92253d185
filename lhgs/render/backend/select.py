"""Raster backends: functions with the signature of ``rasterize_to_pixels_torch``.

"torch" is the pure-PyTorch twin, "cpu" the compiled CPU kernel, "gsplat" gsplat's CUDA
kernel (used for camera models gsplat does not project itself). "auto" picks gsplat for
CUDA tensors and the CPU kernel otherwise.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import torch

from lhgs.render.validation import RenderInputError

RasterFn = Callable[..., tuple[torch.Tensor, torch.Tensor]]

# backend name -> (module, function) of its rasteriser, imported on first use.
_RASTERIZERS = {
    "torch": ("lhgs.render.raster_torch", "rasterize_to_pixels_torch"),
    "cpu": ("lhgs.render.cpu.raster", "rasterize_to_pixels_cpu"),
    "gsplat": ("lhgs.render.backend.gsplat", "rasterize_to_pixels_gsplat"),
}


def resolve_backend(backend: str, device: torch.device) -> str:
    """The concrete backend for ``backend`` ("auto" resolved) on tensors living on ``device``."""
    if backend == "auto":
        return "gsplat" if device.type == "cuda" else "cpu"
    if backend in ("cpu", "gsplat") and (device.type == "cuda") != (backend == "gsplat"):
        raise RenderInputError("backend", f"{backend!r} cannot render tensors on {device}")
    return backend


def rasterizer(backend: str) -> RasterFn:
    module_name, fn_name = _RASTERIZERS[backend]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name != module_name:
            raise
        raise NotImplementedError(f"render backend {backend!r}: {module_name} is not available") from None
    return getattr(module, fn_name)
