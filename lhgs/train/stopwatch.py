"""Per-stage wall-clock time of the training step (render, loss, backward, optimizer, strategy),
accumulated over a run: the breakdown the step-cost benchmark and results.json report."""

from __future__ import annotations

import time
from collections import defaultdict


class Stopwatch:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._last = time.perf_counter()

    def restart(self) -> None:
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        """Charge the time since the previous lap (or restart) to ``stage``."""
        now = time.perf_counter()
        self.seconds[stage] += now - self._last
        self._last = now
