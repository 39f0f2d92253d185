"""The protocol pose and tone modules share: a learned correction per frame.

A ``pose`` or ``tone`` registry entry is a config dataclass that builds the correction of F
frames and its optimiser; the correction is an ``nn.Module`` whose per-frame parameters are
rows (``rows``/``set_rows``), so that the test views can start from their training neighbours'.
"""

from __future__ import annotations

from typing import Any, Protocol

from torch import Tensor, nn


class Correction(Protocol):
    def build(self, n_frames: int) -> nn.Module:
        """The correction of ``n_frames`` frames, at identity."""

    def optimizer(self, module: nn.Module, total_steps: int) -> Any | None:
        """Its optimiser (``step``, ``zero_grad``), or None where nothing is learned."""


class CorrectionModule(Protocol):
    def rows(self) -> dict[str, Tensor]:
        """Per-frame parameters by name, each [F, D]."""

    def set_rows(self, rows: dict[str, Tensor]) -> None: ...
