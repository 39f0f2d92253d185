"""What a run reads of a capture: images and cameras of the train and test views, at the
profile's resolution, and the priors only where some module uses them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lhgs.context.cameras import Cameras
from lhgs.context.render import Needs
from lhgs.data.capture import Capture
from lhgs.data.resize import resize
from lhgs.geometry.convention import normals_gl_to_cv


@dataclass
class ViewSet:
    """A set of frames of one capture."""

    frame_ids: list[int]  # indices into capture.frames, in capture order
    cameras: Cameras  # device poses
    images: Tensor  # [F, H, W, 3] display (sRGB-encoded) colours in [0, 1]
    prior_normals: Tensor | None = None  # [F, H, W, 3] unit, OpenCV camera frame
    prior_depths: Tensor | None = None  # [F, H, W] the prior as stored (its own space and units)


@dataclass
class SceneData:
    train: ViewSet
    test: ViewSet
    # Whether the capture comes with ground-truth poses on every frame: rendered scenes do, real
    # phone captures do not (the paper's densification threshold differs between the two).
    synthetic: bool


def load_scene(capture: Capture, max_width: int | None, needs: Needs) -> SceneData:
    train = _views(capture, capture.train_indices, max_width, needs)
    test = _views(capture, capture.test_indices, max_width, Needs())
    return SceneData(train, test, capture.has_gt_poses)


def _views(capture: Capture, ids: list[int], max_width: int | None, needs: Needs) -> ViewSet:
    intr = capture.frames[ids[0]].intrinsics if ids else capture.frames[0].intrinsics
    factor = 1.0 if max_width is None or intr.width <= max_width else max_width / intr.width
    size = (max(1, round(intr.width * factor)), max(1, round(intr.height * factor)))  # (W, H)
    Ks = []
    for i in ids:
        fi = capture.frames[i].intrinsics
        sx, sy = size[0] / fi.width, size[1] / fi.height
        Ks.append([[fi.fx * sx, 0.0, fi.cx * sx], [0.0, fi.fy * sy, fi.cy * sy], [0.0, 0.0, 1.0]])
    cameras = Cameras(
        viewmats=torch.as_tensor(capture.viewmats(ids), dtype=torch.float32).reshape(-1, 4, 4),
        Ks=torch.as_tensor(np.array(Ks), dtype=torch.float32).reshape(-1, 3, 3),
        width=size[0], height=size[1],
    )
    images = _stack([resize(capture.image(i), size) for i in ids], (size[1], size[0], 3))
    views = ViewSet(list(ids), cameras, images)
    if needs.prior_normal:
        views.prior_normals = _stack([_normal_cv(resize(capture.prior_normal(i), size)) for i in ids],
                                     (size[1], size[0], 3))
    if needs.prior_depth:
        views.prior_depths = _stack([resize(capture.prior_depth_as_depth(i), size) for i in ids], (size[1], size[0]))
    return views


def _normal_cv(normal_gl: np.ndarray) -> np.ndarray:
    """Camera-frame normals [H, W, 3], OpenGL axes -> unit, OpenCV axes (y and z flipped)."""
    n = normals_gl_to_cv(normal_gl)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(norm > 0, n / np.maximum(norm, 1e-12), 0.0).astype(np.float32)


def _stack(arrays: list[np.ndarray], shape: tuple[int, ...]) -> Tensor:
    if not arrays:
        return torch.zeros((0,) + shape)
    return torch.as_tensor(np.stack(arrays), dtype=torch.float32)
