"""The evaluation of a trained model, the same for every method: its stages run in order, each
renders the test views to disk, and every score is read back from those files.

Stages (``STAGES``): the test views as trained (their corrections started from the training
neighbours'), then after test-time refinement of their poses and tones (``lhgs.eval.refine``).
A stage's results carry its name: ``psnr`` and ``psnr_ttr``, ``pose_test_rot_deg_mean`` and
``pose_test_ttr_rot_deg_mean``. The training frames' corrections are scored once, and the PLY
is exported once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import torch

from lhgs.context.clock import Clock
from lhgs.data.capture import Capture
from lhgs.eval.config import EvalConfig
from lhgs.eval.metrics.lpips import load_lpips
from lhgs.eval.predictions import write_predictions
from lhgs.eval.refine import refine_test_views
from lhgs.eval.score import IMAGE_METRICS, score_poses, score_tone, score_views
from lhgs.eval.test_views import starting_corrections
from lhgs.eval.trained import Trained
from lhgs.model.ply import write_gaussian_ply
from lhgs.render.colour.normals import camera_centres
from lhgs.run.atomic import write_json_atomic
from lhgs.run.memory import peak_mb
from lhgs.run.rundir import RunDir


@dataclass(frozen=True)
class Stage:
    name: str  # "" for the first stage: its results keep the plain names
    folder: str  # the RunPaths field of its predictions folder
    refine: bool  # whether test-time refinement runs before it

    def key(self, name: str) -> str:
        return f"{name}_{self.name}" if self.name else name


STAGES = (Stage("", "predictions", refine=False), Stage("ttr", "predictions_ttr", refine=True))


def evaluate(capture: Capture, eval_cfg: EvalConfig, total_steps: int, trained: Trained, rundir: RunDir,
             curve_s: float = 0.0) -> dict[str, Any]:
    """Every stage's predictions and scores, the training frames' corrections scored, the PLY,
    and the run's timings (``curve_s``: time already spent on curve points)."""
    start = time.perf_counter()
    model, scene = trained.model, trained.scene
    sh = model.active_sh_degree(Clock(total_steps).paper(total_steps))
    train_views = train_corrections(trained)
    write_json_atomic(rundir.paths.root / "train_views.json", train_views)
    pose, tone = starting_corrections(trained, eval_cfg)
    ttr_s, ttr_loss = 0.0, []
    for stage in STAGES:
        if stage.refine:
            ttr_start = time.perf_counter()
            ttr_loss = refine_test_views(model, scene.test.cameras, scene.test.images, pose, tone, eval_cfg.ttr_pose,
                                         eval_cfg.ttr_tone, trained.backend, eval_cfg.ttr_steps, sh,
                                         trained.photometric)
            ttr_s = time.perf_counter() - ttr_start
        write_predictions(getattr(rundir.paths, stage.folder), scene.test.frame_ids, model, scene.test.cameras,
                          pose, tone, trained.backend, sh)
    write_gaussian_ply(rundir.paths.gaussians_ply, model.export_params(_mean_centre(scene.train.cameras.viewmats)))
    lpips_model = load_lpips(eval_cfg.lpips)
    out: dict[str, Any] = {}
    for stage in STAGES:
        scores = score_views(capture, getattr(rundir.paths, stage.folder), lpips_model)
        out.update(_stage_results(capture, scene.test.frame_ids, stage, scores))
    if "lpips_unavailable" in scores:
        out["lpips_unavailable"] = scores["lpips_unavailable"]
    else:
        out["lpips_files"] = lpips_model.files  # which weights gave the number
    out.update(_prefixed("pose_train_", score_poses(capture, scene.train.frame_ids, train_views["viewmats"])))
    out.update(_prefixed("tone_train_",
                         score_tone(capture, scene.train.frame_ids, train_views["gain"], train_views["bias"])))
    eval_s = curve_s + time.perf_counter() - start
    out.update({
        "steps": trained.steps_done, "n_gaussians": len(model), "train_s": trained.train_s, "init_s": trained.init_s,
        "init_cache_hit": trained.init_cache_hit, "compile_s": trained.compile_s, "eval_s": eval_s, "ttr_s": ttr_s,
        "ttr_final_loss": ttr_loss[-1] if ttr_loss else None,
        "peak_mem_mb": peak_mb(),
        "all_pruned": len(model) == 0,
        "scene_scale_m": trained.scene_scale_m,
        "prior_sources": capture.prior_sources,  # what made the priors (`lhgs priors`), {} when not recorded
        "stage_s": dict(trained.stage_s),
        **trained.summary,
    })
    return out


def _stage_results(capture: Capture, frames: list[int], stage: Stage, scores: dict[str, Any]) -> dict[str, Any]:
    """One stage's image metrics, per-view lists, and the pose and tone errors of the views it rendered."""
    out = {stage.key(name): scores[name] for name in IMAGE_METRICS}
    out[stage.key("per_view")] = scores["per_view"]
    out.update(_prefixed(stage.key("pose_test") + "_", score_poses(capture, frames, scores["viewmats"])))
    out.update(_prefixed(stage.key("tone_test") + "_", score_tone(capture, frames, scores["gain"], scores["bias"])))
    return out


def train_corrections(trained: Trained) -> dict[str, Any]:
    """The training frames' corrected poses and tones (JSON-ready), the input of their pose and tone errors."""
    cams = trained.scene.train.cameras
    ids = torch.arange(len(cams))
    with torch.no_grad():
        viewmats = trained.pose(cams.viewmats, ids)
        gains, biases = trained.tone.gain_bias(ids)
    return {"frames": trained.scene.train.frame_ids, "viewmats": viewmats.tolist(), "gain": gains.tolist(),
            "bias": biases.tolist()}


def _mean_centre(viewmats: torch.Tensor) -> torch.Tensor:
    """The mean camera centre [3] of world-to-camera ``viewmats`` [F, 4, 4] (where a view-dependent
    model is exported from)."""
    return camera_centres(viewmats).mean(0) if len(viewmats) else viewmats.new_zeros(3)


def _prefixed(prefix: str, scores: dict[str, Any] | None) -> dict[str, Any]:
    return {} if scores is None else {prefix + k: v for k, v in scores.items()}
