"""curve.csv: test PSNR and SSIM at points of training, against training time.

The training loop calls ``CurveWriter`` at its curve points; the time spent here is counted
apart (``seconds``), so that training time stays training time.
"""

from __future__ import annotations

import time

from lhgs.context.clock import Clock
from lhgs.eval.config import EvalConfig
from lhgs.eval.metrics.image_metrics import psnr, ssim
from lhgs.eval.predictions import render_view
from lhgs.eval.test_views import starting_corrections
from lhgs.eval.trained import Trained
from lhgs.run.rundir import RunDir


class CurveWriter:
    def __init__(self, eval_cfg: EvalConfig, total_steps: int, rundir: RunDir):
        self.eval_cfg, self.clock, self.rundir = eval_cfg, Clock(total_steps), rundir
        self.seconds = 0.0  # spent scoring curve points

    def __call__(self, step: int, train_s: float, trained: Trained) -> None:
        """Append the row (train_s, step, n_gaussians, test psnr, ssim) of ``step``."""
        start = time.perf_counter()
        pose, tone = starting_corrections(trained, self.eval_cfg)
        test = trained.scene.test
        sh_degree = trained.model.active_sh_degree(self.clock.paper(step))
        scores: dict[str, list[float]] = {"psnr": [], "ssim": []}
        for k in range(len(test.frame_ids)):
            image, _, _ = render_view(trained.model, test.cameras, k, pose, tone, trained.backend, sh_degree)
            scores["psnr"].append(psnr(image, test.images[k]))
            scores["ssim"].append(ssim(image, test.images[k]))
        row = {"train_s": round(train_s, 4), "step": step, "n_gaussians": len(trained.model)}
        row.update({k: round(sum(v) / len(v), 4) if v else "" for k, v in scores.items()})
        self.rundir.curve_row(row)
        self.seconds += time.perf_counter() - start
