"""The one object every slot's hooks receive: what the current step rendered, and from where.

The trainer fills it once per step; modules read what they need and write only their own
entries (a strategy its ``state``, a regularizer nothing). No hook takes another argument, so
the loop never branches on a module's type.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from lhgs.model.base import Model
from lhgs.train.clock import Clock


@dataclass
class Cameras:
    """Pinhole cameras of a set of frames, in the renderer's convention."""

    viewmats: Tensor  # [F, 4, 4] OpenCV world-to-camera, metres
    Ks: Tensor  # [F, 3, 3] pixels
    width: int
    height: int

    def __len__(self) -> int:
        return int(self.viewmats.shape[0])


@dataclass
class Render:
    """One step's render of C views."""

    image: Tensor  # [C, H, W, 3] display (sRGB-encoded) colours, after the tone module
    raw_image: Tensor  # [C, H, W, 3] before the tone module
    alphas: Tensor  # [C, H, W, 1]
    depth: Tensor | None  # [C, H, W, 1] expected z-depth (metres), where a module asked for it
    normals: Tensor | None  # [C, H, W, 3] unit camera-frame normals (OpenCV axes), where asked
    meta: dict[str, Any]  # the renderer's meta: means2d (with .grad / .absgrad), radii, ...


@dataclass
class Priors:
    """Monocular priors of the rendered views, where some module uses them (else None)."""

    # [C, H, W] the depth prior in the depth space (Capture.prior_depth_as_depth; no term reads it yet)
    depth: Tensor | None = None
    normal: Tensor | None = None  # [C, H, W, 3] unit normals, camera frame, OpenCV axes, facing the camera


@dataclass
class StepContext:
    step: int  # 0-based step of this run
    clock: Clock
    model: Model
    frame_ids: Tensor  # [C] positions of the rendered views in ``train_cameras``
    cameras: Cameras  # the rendered views, poses as corrected by the pose module
    train_cameras: Cameras  # every training view (device poses), e.g. for image-overlap tests
    target: Tensor  # [C, H, W, 3] the captured images, display colours in [0, 1]
    render: Render | None = None
    priors: Priors = field(default_factory=Priors)
    state: dict[str, Any] = field(default_factory=dict)  # the strategy's running state
    generator: torch.Generator = field(default_factory=torch.Generator)
    losses: dict[str, Tensor] = field(default_factory=dict)  # weighted terms, for the log
    # Render this step's views again with some activated tensors replaced (render_views'
    # ``replace``) and the channels of ``needs``: a term's own pass (DNGaussian's depth passes).
    rerender: Callable[..., Render] | None = None
