"""The interface of a ``model`` registry entry: what the trainer, the strategies and the
evaluation ask of the thing being optimised.

A model hands the shared renderer activated Gaussians for given cameras (``renderables``). A
plain Gaussian set (``gaussians``) gives the same Gaussians to every view; a neural one
(``scaffold``) decodes them per view, so it returns one group per view. Everything else the
loop needs is optimisation plumbing and export.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from torch import Tensor


@dataclass
class Renderables:
    """Renderer inputs for the views ``views`` (a slice of the cameras passed in)."""

    views: slice
    means: Tensor  # [N, 3] world, metres
    quats: Tensor  # [N, 4] (w, x, y, z), normalised by the renderer
    scales: Tensor  # [N, 3] metres
    opacities: Tensor  # [N] in (0, 1)
    colors: Tensor  # [N, K, 3] SH coefficients (sh_degree set), or [C, N, 3] / [N, 3] colours
    sh_degree: int | None  # None: ``colors`` are plain display colours
    meta: dict[str, Any] = field(default_factory=dict)  # model-specific, merged into the render's meta


class Model(Protocol):
    """The trainable model. ``params`` holds the per-primitive rows that strategies change through
    ``lhgs.model.surgery``, each with its own single-group Adam in ``optimizers``."""

    params: dict[str, Tensor]
    optimizers: dict[str, Any]

    def __len__(self) -> int:
        """Gaussians the model can render at most (the count reported beside every metric)."""

    def renderables(self, viewmats: Tensor, Ks: Tensor, width: int, height: int, sh_degree: int, cpu: bool,
                    replace: dict[str, Tensor] | None = None) -> list[Renderables]:
        """Renderer inputs for C views (``viewmats`` [C, 4, 4] OpenCV world-to-camera, ``Ks`` [C, 3, 3]);
        ``cpu``: the compiled backend, which takes colours already evaluated per view."""

    def tensors(self) -> dict[str, Tensor]:
        """Every learnable tensor by name (to freeze them, and for the non-finite guard)."""

    def guarded(self) -> dict[str, Tensor]:
        """``tensors()`` plus the activated values a render takes (a finite raw value can overflow)."""

    def schedule(self, progress: float) -> None:
        """Set the learning rates for training progress in [0, 1]."""

    def active_sh_degree(self, paper_step: float) -> int: ...

    def step(self, visible: Tensor | None = None, out_of_view: frozenset[str] = frozenset()) -> None:
        """One optimiser step; ``visible`` [N] bool: the Gaussians the step's views saw (None: not
        known), which a model with visible-only Adam alone updates; ``out_of_view``: the parameters
        some loss term gives a gradient on Gaussians out of view too (its ``rows_out_of_view``)."""

    def zero_grad(self) -> None: ...

    def export_params(self, camera_centre: Tensor) -> dict[str, Tensor]:
        """Raw Gaussians in the 3DGS ``.ply`` layout (``lhgs.model.ply``), seen from ``camera_centre``
        [3] (world, metres) where the model is view-dependent."""
