"""Adam whose learning rates decay exponentially to a fraction of their start over a run: the
optimiser of the per-frame pose and tone corrections (and their test-time refinement)."""

from __future__ import annotations

import torch


class DecayingAdam:
    def __init__(self, groups: list[dict], total_steps: int, final_ratio: float):
        self.optimizer = torch.optim.Adam(groups, eps=1e-15)
        gamma = final_ratio ** (1.0 / max(1, total_steps))
        self.scheduler = torch.optim.lr_scheduler.ExponentialLR(self.optimizer, gamma=gamma)

    def step(self) -> None:
        self.optimizer.step()
        self.scheduler.step()

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)
