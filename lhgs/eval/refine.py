"""Test-time refinement (LighthouseGS §4.2, after CF-3DGS): with the Gaussians frozen, optimise
the test views' pose residuals and tones against their images, then score again.

All test views are refined together, one batch of C views per step; their parameters are
independent, so this equals refining each view alone for the same number of steps.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.context.cameras import Cameras
from lhgs.context.render import render_views
from lhgs.model.base import Model
from lhgs.regularizer.photometric import Photometric
from lhgs.render.backend.config import RendererConfig


def refine_test_views(model: Model, cameras: Cameras, images: Tensor, pose: torch.nn.Module,
                      tone: torch.nn.Module, pose_cfg, tone_cfg, backend: RendererConfig, steps: int,
                      sh_degree: int, loss_fn: Photometric, batch: int = 8) -> list[float]:
    """Refine ``pose`` / ``tone`` (modules over the C test views) in place for ``steps`` steps against
    ``loss_fn``; ``images`` [C, H, W, 3]. Returns the mean photometric loss of each step."""
    if steps == 0 or len(cameras) == 0:
        return []
    tensors = model.tensors()
    frozen = {k: p.requires_grad for k, p in tensors.items()}
    for p in tensors.values():
        p.requires_grad_(False)
    optims = [o for o in (pose_cfg.optimizer(pose, steps), tone_cfg.optimizer(tone, steps)) if o]
    history = []
    try:
        for _ in range(steps):
            total = 0.0
            for start in range(0, len(cameras), batch):
                ids = torch.arange(start, min(start + batch, len(cameras)))
                viewmats = pose(cameras.viewmats[ids], ids)
                render = render_views(model, viewmats, cameras.Ks[ids], cameras.width, cameras.height, backend,
                                      sh_degree)
                image = tone(render.raw_image, ids)
                loss = loss_fn.value(image, images[ids]) * len(ids)
                loss.backward()
                total += float(loss.detach())
            for opt in optims:
                opt.step()
                opt.zero_grad()
            history.append(total / len(cameras))
    finally:
        for k, p in tensors.items():
            p.requires_grad_(frozen[k])
    return history
