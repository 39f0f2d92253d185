"""Checks on the renderer's inputs: shapes, finiteness and option values, each error naming the tensor."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from lhgs.errors import LhgsError

RENDER_MODES = ("RGB", "D", "ED", "RGB+D", "RGB+ED")
CAMERA_MODELS = ("pinhole", "equirect")
BACKENDS = ("auto", "cpu", "torch", "gsplat")
RASTERIZE_MODES = ("classic", "antialiased")


class RenderInputError(LhgsError, ValueError):
    """A renderer input has a wrong shape, a non-finite value or an unknown option."""

    def __init__(self, name: str, problem: str):
        self.name, self.problem = name, problem
        super().__init__(f"rasterize: {name}: {problem}")


def check_shape(name: str, t: Tensor, expected: Sequence[int | str]) -> None:
    """``expected`` holds sizes or symbolic names (any size, e.g. "N"); the rank must match."""
    if not isinstance(t, Tensor):
        raise RenderInputError(name, f"expected a torch.Tensor, got {type(t).__name__}")
    if t.dim() != len(expected) or any(isinstance(e, int) and s != e for s, e in zip(t.shape, expected)):
        shown = ", ".join(str(e) for e in expected)
        raise RenderInputError(name, f"shape {tuple(t.shape)} does not match [{shown}]")


def check_finite(name: str, t: Tensor) -> None:
    if not torch.is_floating_point(t):
        raise RenderInputError(name, f"expected a floating-point tensor, got {t.dtype}")
    # One reduction on the fast path (NaN and Inf both survive abs + amax); counting is
    # only for the error message.
    if t.numel() == 0 or bool(torch.isfinite(t.abs().amax())):
        return
    kind = "NaN" if bool(torch.isnan(t).any()) else "Inf"
    n_bad = int((~torch.isfinite(t)).sum())
    raise RenderInputError(name, f"contains {kind} ({n_bad} non-finite of {t.numel()} values)")


def check_all_finite(tensors: dict[str, Tensor]) -> None:
    """``check_finite`` of each of ``tensors``, with one reduction per tensor and one host sync in
    all on the fast path (the renderer's inputs are checked every step); the slow path names the
    first bad tensor."""
    with torch.no_grad():  # peaks of parameters that require grad would otherwise record graph nodes
        peaks = [t.abs().amax().float() for t in tensors.values() if torch.is_floating_point(t) and t.numel()]
        if len(peaks) == len(tensors) and bool(torch.isfinite(torch.stack(peaks)).all()):
            return
    for name, t in tensors.items():
        check_finite(name, t)


def check_option(name: str, value: object, allowed: Sequence[object]) -> None:
    if value not in allowed:
        raise RenderInputError(name, f"{value!r} is not one of {', '.join(map(repr, allowed))}")


def check_colors(colors: Tensor, n_gaussians: int, n_cameras: int, sh_degree: int | None) -> None:
    """Features [N, D] / [C, N, D], or SH coefficients [N, K, 3] / [C, N, K, 3] when ``sh_degree`` is set."""
    per_camera = 1 if sh_degree is None else 2
    layouts = (("N", "D"), ("C", "N", "D")) if sh_degree is None else (("N", "K", 3), ("C", "N", "K", 3))
    if not isinstance(colors, Tensor) or colors.dim() not in (per_camera + 1, per_camera + 2):
        got = tuple(colors.shape) if isinstance(colors, Tensor) else type(colors).__name__
        raise RenderInputError("colors",
                               f"{got} matches neither [{', '.join(layouts[0])}] nor [{', '.join(layouts[1])}]")
    layout = layouts[colors.dim() - per_camera - 1]
    expected = [{"N": n_gaussians, "C": n_cameras}.get(e, e) if isinstance(e, str) else e for e in layout]
    check_shape("colors", colors, expected)
    if sh_degree is not None and colors.shape[-2] < (sh_degree + 1) ** 2:
        raise RenderInputError("colors", f"{colors.shape[-2]} SH coefficients, "
                                         f"sh_degree = {sh_degree} needs {(sh_degree + 1) ** 2}")


def check_inputs(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    colors: Tensor,
    viewmats: Tensor,
    Ks: Tensor,
    width: int,
    height: int,
    sh_degree: int | None,
    backgrounds: Tensor | None,
) -> None:
    """Shapes of every tensor argument of ``rasterize`` and finiteness of their values."""
    check_shape("means", means, ("N", 3))
    N = means.shape[0]
    check_shape("quats", quats, (N, 4))
    check_shape("scales", scales, (N, 3))
    check_shape("opacities", opacities, (N,))
    check_shape("viewmats", viewmats, ("C", 4, 4))
    C = viewmats.shape[0]
    check_shape("Ks", Ks, (C, 3, 3))
    if sh_degree is not None and not 0 <= sh_degree <= 3:
        raise RenderInputError("sh_degree", f"{sh_degree} is outside the supported degrees 0 to 3")
    check_colors(colors, N, C, sh_degree)
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise RenderInputError(name, f"{value!r} is not a positive integer number of pixels")
    tensors = {"means": means, "quats": quats, "scales": scales, "opacities": opacities,
               "colors": colors, "viewmats": viewmats, "Ks": Ks}
    if backgrounds is not None:
        n_channels = 3 if sh_degree is not None else colors.shape[-1]
        check_shape("backgrounds", backgrounds, (C, n_channels))
        tensors["backgrounds"] = backgrounds
    check_all_finite(tensors)
