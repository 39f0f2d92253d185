"""The paper's 30k-step schedule mapped onto a profile's length.

Every milestone in a config (refine start and stop, reset interval, SH degree interval, ...) is
written on the paper's clock of ``PAPER_STEPS`` steps, so one method file serves every profile;
a run of S steps maps paper step k to round(k * S / PAPER_STEPS), and an interval never below one
step.
"""

from __future__ import annotations

from dataclasses import dataclass

# 3DGS and gsplat train for 30k steps; LighthouseGS follows 3DGS (docs/paper.md §4).
PAPER_STEPS = 30_000


@dataclass(frozen=True)
class Clock:
    total_steps: int

    @property
    def ratio(self) -> float:
        return self.total_steps / PAPER_STEPS

    def at(self, paper_step: float) -> int:
        """The run's step for a milestone at ``paper_step`` (0 stays 0)."""
        return int(round(paper_step * self.ratio))

    def interval(self, paper_interval: float) -> int:
        """The run's length of an interval of ``paper_interval`` steps, at least 1."""
        return max(1, int(round(paper_interval * self.ratio)))

    def paper(self, step: int) -> float:
        """The paper-clock position of the run's ``step``."""
        return step / self.ratio

    def every(self, step: int, paper_interval: float) -> bool:
        """Whether ``step`` > 0 falls on the mapped interval."""
        return step > 0 and step % self.interval(paper_interval) == 0

    def progress(self, step: int) -> float:
        """Fraction of the run done at ``step``, in [0, 1]."""
        return min(1.0, step / max(1, self.total_steps))
