"""The NaN guard: a non-finite loss term or parameter stops the run with an error naming the
step and the tensor, so a diverged run is marked failed and no NaN reaches a results file."""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.errors import LhgsError


class NonFiniteError(LhgsError):
    def __init__(self, step: int, tensor: str, detail: str):
        self.step, self.tensor = step, tensor
        super().__init__(f"step {step}: {tensor} is not finite ({detail})")


def check_finite(step: int, tensors: dict[str, Tensor]) -> None:
    """Raise NonFiniteError for the first of ``tensors`` holding a NaN or an infinity."""
    for name, value in tensors.items():
        if not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise NonFiniteError(step, name, f"{bad} of {value.numel()} values")
