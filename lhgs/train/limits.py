"""Resource limits of a run: a cap on the Gaussian count and one on resident memory, checked
every step, so that a run that outgrows the machine stops with an error naming the step and the
number before the machine swaps (the sweep records it as failed and goes on).

The memory cap defaults to 80 % of the machine's physical memory: swapping would stall every
other run of a sweep too, and a run that large has no result worth waiting for on this machine.
"""

from __future__ import annotations

from dataclasses import dataclass

from lhgs.config import require_positive
from lhgs.errors import LhgsError
from lhgs.run.memory import physical_memory_mb, resident_mb


class ResourceLimitError(LhgsError):
    def __init__(self, step: int, what: str, value: float, limit: float):
        self.step, self.what = step, what
        super().__init__(f"step {step}: {what} {value:.0f} exceeds the limit {limit:.0f} "
                         f"(limits.max_{what.replace(' ', '_')}; raise it or lower the growth cap)")


@dataclass(frozen=True)
class LimitsConfig:
    # Most Gaussians a run may hold (None: no cap beyond the strategy's growth cap).
    max_gaussians: int | None = None
    # Most resident memory (MiB) the process may use; None: 80 % of physical memory.
    max_memory_mb: float | None = None

    def validate(self) -> None:
        require_positive(self, "max_gaussians", "max_memory_mb")

    def memory_limit_mb(self) -> float | None:
        if self.max_memory_mb is not None:
            return self.max_memory_mb
        total = physical_memory_mb()
        return None if total is None else 0.8 * total

    def check(self, step: int, n_gaussians: int) -> None:
        if self.max_gaussians is not None and n_gaussians > self.max_gaussians:
            raise ResourceLimitError(step, "gaussians", n_gaussians, self.max_gaussians)
        limit = self.memory_limit_mb()
        if limit is not None:
            rss = resident_mb()
            if rss is not None and rss > limit:
                raise ResourceLimitError(step, "memory mb", rss, limit)
