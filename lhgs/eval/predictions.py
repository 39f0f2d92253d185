"""Rendering the test views to disk: the only thing a method hands to scoring.

Layout of a predictions folder:
  images/NNNN.png  8-bit sRGB render of capture frame NNNN (after its tone correction)
  depth/NNNN.npy   float32 [H, W] expected z-depth in metres (0 where nothing was rendered)
  views.json       per view: frame index, image and depth files, the world-to-camera pose used
                   (OpenCV, metres), its tone gain and bias, and the image size
Scores are computed from these files alone (``lhgs.eval.score``), for every method alike.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import Tensor

from lhgs.context.cameras import Cameras
from lhgs.context.render import Needs, Render, render_views
from lhgs.model.base import Model
from lhgs.render.backend.config import RendererConfig
from lhgs.run.atomic import write_json_atomic

VIEWS = "views.json"


def render_view(model: Model, cameras: Cameras, k: int, pose: torch.nn.Module, tone: torch.nn.Module,
                backend: RendererConfig, sh_degree: int, needs: Needs = Needs()) -> tuple[Tensor, Tensor, Render]:
    """View ``k`` of ``cameras`` through its corrections: (image [H, W, 3] clamped to [0, 1],
    corrected world-to-camera [4, 4], the render)."""
    ids = torch.tensor([k])
    viewmat = pose(cameras.viewmats[ids], ids)
    render = render_views(model, viewmat, cameras.Ks[ids], cameras.width, cameras.height, backend, sh_degree, needs)
    return tone(render.raw_image, ids)[0].clamp(0, 1), viewmat[0], render


def write_predictions(folder: Path, frame_ids: list[int], model: Model, cameras: Cameras,
                      pose: torch.nn.Module, tone: torch.nn.Module, backend: RendererConfig, sh_degree: int) -> Path:
    """Render every view of ``cameras`` (corrected by ``pose`` and ``tone``) into ``folder``."""
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / "depth").mkdir(parents=True, exist_ok=True)
    views = []
    with torch.no_grad():
        gains, biases = tone.gain_bias(torch.arange(len(frame_ids)))
        for k, frame in enumerate(frame_ids):
            image, viewmat, render = render_view(model, cameras, k, pose, tone, backend, sh_degree, Needs(depth=True))
            depth = (render.depth[0, ..., 0] * (render.alphas[0, ..., 0] > 1e-3)).numpy().astype(np.float32)
            name = f"{frame:04d}"
            cv2.imwrite(str(folder / "images" / f"{name}.png"),
                        np.round(image.numpy()[..., ::-1] * 255).astype(np.uint8))
            np.save(folder / "depth" / f"{name}.npy", depth)
            views.append({
                "frame": frame, "image": f"images/{name}.png", "depth": f"depth/{name}.npy",
                "viewmat": viewmat.tolist(), "width": cameras.width, "height": cameras.height,
                "gain": gains[k].tolist(), "bias": biases[k].tolist(),
            })
    write_json_atomic(folder / VIEWS, {"views": views})
    return folder


def read_views(folder: Path) -> list[dict]:
    return json.loads((folder / VIEWS).read_text())["views"]
