"""Progress of a run: a live line on a terminal (step, loss, PSNR, Gaussians, steps/s, ETA) and
plain periodic log lines elsewhere (CI logs, sweeps, files)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from torch import Tensor

from lhgs.eval.metrics.image_metrics import psnr


class Progress:
    def __init__(self, total_steps: int, log_every: int, sink: Callable[[str], None] | None = None,
                 live: bool | None = None):
        self.total, self.log_every = total_steps, log_every
        self.sink = sink
        self.live = sys.stderr.isatty() if live is None else live
        self.start = time.perf_counter()
        self._bar = None
        if self.live:
            from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self._bar = RichProgress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                                     TimeRemainingColumn(), transient=True)
            self._task = self._bar.add_task("train", total=total_steps, info="")
            self._bar.start()

    def update(self, step: int, loss: Tensor, image: Tensor, target: Tensor, n_gaussians: int, train_s: float) -> None:
        """Show ``step``; the loss (a scalar) and the training view's PSNR (``image`` and ``target``
        [H, W, 3]) are read only on steps that display them, not on every step of the hot loop."""
        logged = (step + 1) % self.log_every == 0 or step + 1 == self.total
        if self._bar is None and not logged:
            return
        rate = (step + 1) / max(train_s, 1e-9)
        eta = (self.total - step - 1) / max(rate, 1e-9)
        info = (f"step {step + 1}/{self.total} loss {float(loss.detach()):.4f} psnr {psnr(image.detach(), target):.2f} "
                f"gaussians {n_gaussians} {rate:.1f} steps/s")
        if self._bar is not None:
            self._bar.update(self._task, completed=step + 1, info=info)
        if logged:
            line = f"{info} eta {eta:.0f}s"
            if self.sink is not None:
                self.sink(line)
            if not self.live:
                print(line, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
