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

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import Render
from lhgs.model.base import Model


@dataclass
class Priors:
    """Monocular priors of the rendered views, where some module uses them (else None)."""

    # [C, H, W] the depth prior in the depth space (Capture.prior_depth_as_depth; no term reads it yet)
    depth: Tensor | None = None
    normal: Tensor | None = None  # [C, H, W, 3] unit normals, camera frame, OpenCV axes, facing the camera


@dataclass(kw_only=True)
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
