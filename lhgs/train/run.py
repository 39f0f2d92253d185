"""One run, end to end: train, render the test views to disk, refine them at test time, score
everything from disk, and leave a self-describing run directory (``lhgs.run.rundir``) whose
completion marker is written last."""

from __future__ import annotations

import time
import traceback
from pathlib import Path
from typing import Any

import torch

from lhgs import numerics
from lhgs.data.capture import Capture
from lhgs.data.validate import validate_capture
from lhgs.eval.image_metrics import psnr, ssim
from lhgs.eval.lpips import load_lpips
from lhgs.eval.predictions import render_view, write_predictions
from lhgs.eval.refine import refine_test_views
from lhgs.eval.score import read_json, score_poses, score_tone, score_views
from lhgs.eval.test_views import interpolate_rows
from lhgs.init.cache import capture_fingerprint
from lhgs.model.ply import write_gaussian_ply
from lhgs.render.colour.normals import camera_centres
from lhgs.run.atomic import write_json_atomic
from lhgs.run.memory import peak_mb, reset_peak
from lhgs.run.rundir import RunDir, config_id
from lhgs.train.clock import Clock
from lhgs.train.config import TrainConfig, resolved
from lhgs.train.guard import NonFiniteError
from lhgs.train.loop import Trained, train
from lhgs.train.progress import Progress


def run(capture_dir: str | Path, cfg: TrainConfig, out: str | Path, overrides: list[str] = (),
        live: bool | None = None, extra_ids: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train and evaluate ``cfg`` on the capture; returns the results written to ``out/results.json``.
    ``extra_ids`` join (and may replace) the ids: a sweep's run id, row label, scene name and study."""
    validate_capture(capture_dir)  # a broken capture fails here, before the run folder exists
    numerics.check(cfg.numerics)  # a process in the other mode fails here too
    numerics.apply_threads()
    capture = Capture.load(capture_dir)
    reset_peak()
    rundir = RunDir.create(out)
    rundir.start_attempt()
    config = resolved(cfg)
    rundir.write_config(config, list(overrides))
    rundir.write_environment()
    ids = {
        "method": cfg.method, "profile": cfg.profile, "scene": capture.root.name, "seed": cfg.seed,
        "numerics": cfg.numerics,
        "config_hash": config_id(config), "capture_fingerprint": capture_fingerprint(capture),
    }
    ids["run_id"] = config_id({"config": config, "capture": ids["capture_fingerprint"]})
    ids.update(extra_ids or {})
    progress = Progress(cfg.steps, cfg.log_every, sink=rundir.log, live=live)
    timers = {"eval_s": 0.0}
    try:
        trained = train(capture, cfg, on_curve=_curve_writer(cfg, rundir, timers), progress=progress)
        results = {"ids": ids, **_evaluate(capture, cfg, trained, rundir, timers)}
    except NonFiniteError as err:
        rundir.mark_failed(err.step, str(err), traceback.format_exc())
        raise
    except BaseException as err:
        rundir.mark_failed(None, f"{type(err).__name__}: {err}", traceback.format_exc())
        raise
    finally:
        progress.close()
    rundir.write_results(results)
    rundir.mark_complete()
    return results


def _curve_writer(cfg: TrainConfig, rundir: RunDir, timers: dict[str, float]):
    """A curve hook writing (train_s, step, n_gaussians, test psnr, ssim) rows to curve.csv."""

    def on_curve(step: int, train_s: float, trained: Trained) -> None:
        start = time.perf_counter()
        pose, tone = test_corrections(trained, cfg)
        test = trained.scene.test
        sh_degree = trained.model.active_sh_degree(Clock(cfg.steps).paper(step))
        scores: dict[str, list[float]] = {"psnr": [], "ssim": []}
        for k in range(len(test.frame_ids)):
            image, _, _ = render_view(trained.model, test.cameras, k, pose, tone, trained.modules.backend, sh_degree)
            scores["psnr"].append(psnr(image, test.images[k]))
            scores["ssim"].append(ssim(image, test.images[k]))
        row = {"train_s": round(train_s, 4), "step": step, "n_gaussians": len(trained.model)}
        row.update({k: round(sum(v) / len(v), 4) if v else "" for k, v in scores.items()})
        rundir.curve_row(row)
        timers["eval_s"] += time.perf_counter() - start

    return on_curve


def test_corrections(trained: Trained, cfg: TrainConfig) -> tuple[torch.nn.Module, torch.nn.Module]:
    """Pose and tone modules over the test views, started from their training neighbours' corrections."""
    train_ids, test_ids = trained.scene.train.frame_ids, trained.scene.test.frame_ids
    pose, tone = cfg.eval.ttr_pose.build(len(test_ids)), cfg.eval.ttr_tone.build(len(test_ids))
    pose.set_rows(interpolate_rows(trained.pose.rows(), train_ids, test_ids))
    tone.set_rows(interpolate_rows(trained.tone.rows(), train_ids, test_ids))
    return pose, tone


def _evaluate(capture: Capture, cfg: TrainConfig, trained: Trained, rundir: RunDir, timers: dict[str, float]) -> dict:
    """Predictions before and after test-time refinement, scored from disk, and every timing."""
    start = time.perf_counter()
    model, scene, backend = trained.model, trained.scene, trained.modules.backend
    sh = model.active_sh_degree(Clock(cfg.steps).paper(cfg.steps))
    paths = rundir.paths
    _write_train_corrections(trained, paths.root / "train_views.json")
    pose, tone = test_corrections(trained, cfg)
    write_predictions(paths.predictions, scene.test.frame_ids, model, scene.test.cameras, pose, tone, backend, sh)
    ttr_start = time.perf_counter()
    ttr_loss = refine_test_views(model, scene.test.cameras, scene.test.images, pose, tone, cfg.eval.ttr_pose,
                                 cfg.eval.ttr_tone, backend, cfg.eval.ttr_steps, sh)
    ttr_s = time.perf_counter() - ttr_start
    write_predictions(paths.predictions_ttr, scene.test.frame_ids, model, scene.test.cameras, pose, tone, backend, sh)
    write_gaussian_ply(paths.gaussians_ply, model.export_params(_mean_centre(scene.train.cameras.viewmats)))
    lpips_model = load_lpips(cfg.eval.lpips)
    out: dict[str, Any] = {}
    for suffix, folder in (("", paths.predictions), ("_ttr", paths.predictions_ttr)):
        scores = score_views(capture, folder, lpips_model)
        for name in ("psnr", "ssim", "lpips", "depth_abs_rel"):
            out[name + suffix] = scores[name]
        out["per_view" + suffix] = scores["per_view"]
        out.update(_prefixed(f"pose_test{suffix}_", score_poses(capture, scene.test.frame_ids, scores["viewmats"])))
        out.update(_prefixed(f"tone_test{suffix}_",
                             score_tone(capture, scene.test.frame_ids, scores["gain"], scores["bias"])))
    if "lpips_unavailable" in scores:
        out["lpips_unavailable"] = scores["lpips_unavailable"]
    train_views = read_json(paths.root / "train_views.json")
    out.update(_prefixed("pose_train_", score_poses(capture, scene.train.frame_ids, train_views["viewmats"])))
    out.update(_prefixed("tone_train_",
                         score_tone(capture, scene.train.frame_ids, train_views["gain"], train_views["bias"])))
    timers["eval_s"] += time.perf_counter() - start
    out.update({
        "steps": trained.steps_done, "n_gaussians": len(model), "train_s": trained.train_s, "init_s": trained.init_s,
        "init_cache_hit": trained.init_cache_hit, "eval_s": timers["eval_s"], "ttr_s": ttr_s,
        "ttr_final_loss": ttr_loss[-1] if ttr_loss else None,
        "peak_mem_mb": peak_mb(),
        "all_pruned": len(model) == 0,
        "stage_s": dict(trained.stage_s),
        "n_resets": trained.strategy_state.get("n_resets", 0),
    })
    return out


def _write_train_corrections(trained: Trained, path: Path) -> None:
    """The training frames' corrected poses and tones, the input of their pose and tone errors."""
    cams = trained.scene.train.cameras
    ids = torch.arange(len(cams))
    with torch.no_grad():
        viewmats = trained.pose(cams.viewmats, ids)
        gains, biases = trained.tone.gain_bias(ids)
    write_json_atomic(path, {"frames": trained.scene.train.frame_ids, "viewmats": viewmats.tolist(),
                             "gain": gains.tolist(), "bias": biases.tolist()})


def _mean_centre(viewmats: torch.Tensor) -> torch.Tensor:
    """The mean camera centre [3] of world-to-camera ``viewmats`` [F, 4, 4] (where a view-dependent
    model is exported from)."""
    return camera_centres(viewmats).mean(0) if len(viewmats) else viewmats.new_zeros(3)


def _prefixed(prefix: str, scores: dict[str, Any] | None) -> dict[str, Any]:
    return {} if scores is None else {prefix + k: v for k, v in scores.items()}
