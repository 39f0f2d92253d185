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


def check_loss(step: int, total: Tensor, terms: dict[str, Tensor]) -> None:
    """Raise NonFiniteError naming the first non-finite loss term, or the sum where finite terms
    overflowed. A sum is finite exactly when every term is and it does not overflow, so the
    fast path is one check of ``total`` (a check per term was ~40 ATen calls a step)."""
    if bool(torch.isfinite(total)):
        return
    check_finite(step, {f"loss.{name}": value for name, value in terms.items()})
    raise NonFiniteError(step, "loss", f"the sum of finite terms overflowed to {float(total)}")
