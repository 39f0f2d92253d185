"""Compile the renderer's CPU kernels before a run's clock starts.

The C++ extension is built on its first load and numba compiles its kernels on their first
call (or reads them from its cache, keyed by the source file's path and time). Both would
otherwise land in the first training step, so the first run of a sweep on a fresh checkout
reported a train time 2.5x its seeds' (3DGS† on playroom: 254 s against 93-104 s). One forward
and backward of a tiny scene through every compiled path a run can take (SH colours,
camera-frame normals and their pose gradient, expected depth, absolute gradients) compiles all
of them; the kernels are typed by dtype, rank and layout only, so the run's calls reuse them.
"""

from __future__ import annotations

import time

import torch

from lhgs.render.backend.config import RendererConfig
from lhgs.render.backend.select import resolve_backend
from lhgs.render.colour.normals import camera_centres
from lhgs.render.colour.sh_fused import sh_colors

_WARM_PX = 16  # one tile
_SH_COEFFS = 16  # degree 3, the highest any method uses


def compile_kernels(backend: RendererConfig) -> float:
    """Seconds spent compiling or loading the kernels of ``backend`` (0 where it has none on the CPU).

    Uses no random numbers and leaves no state behind but the compiled code, so a run's
    results do not depend on whether it was called."""
    if resolve_backend(backend.backend, torch.device("cpu")) != "cpu":
        return 0.0
    start = time.perf_counter()
    means = torch.tensor([[0.0, 0.0, 2.0], [0.05, -0.03, 2.5]], requires_grad=True)  # [2, 3] metres
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.9, 0.1, 0.2, 0.0]], requires_grad=True)
    scales = torch.full((2, 3), 0.05, requires_grad=True)
    opacities = torch.full((2,), 0.8, requires_grad=True)
    sh0 = torch.full((2, 1, 3), 0.5, requires_grad=True)
    shN = torch.full((2, _SH_COEFFS - 1, 3), 0.1, requires_grad=True)
    viewmat = torch.eye(4)[None].requires_grad_()  # [1, 4, 4]; a pose module's gradient takes its own kernel
    K = torch.tensor([[[20.0, 0.0, 8.0], [0.0, 20.0, 8.0], [0.0, 0.0, 1.0]]])  # [1, 3, 3] pixels
    colors = sh_colors(sh0, shN, 3, means, camera_centres(viewmat))  # [1, 2, 3], as GaussianModel renders
    image, alphas, meta = backend.render(means, quats, scales, opacities, colors, viewmat, K, _WARM_PX, _WARM_PX,
                                         render_mode="RGB+ED", absgrad=True, render_normals=True)
    (image.sum() + alphas.sum() + meta["normals"].sum()).backward()
    return time.perf_counter() - start
