"""Stiff captures and optimization settings, trained end to end on a tiny synthesized room
(48x36, 12 frames, 100 steps) through ``lhgs.train.run.run``, the path every run takes:
exposure gains of 0.05 and 20, saturated and black frames, ten times the default drift, priors
with zero, negative or huge values, typical inverse-depth priors through 3DGS's resets, a learning
rate 1000 times the default, every Gaussian pruned, and a test view that sees nothing."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from lhgs.data.capture import Capture
from lhgs.stability.case import Case, Observation

# 100 steps with the smoke profile's clock would refine every step and reset opacities every 10:
# refining every 10 steps under a cap, without resets, trains the tiny room to ~15 dB, where
# black renders score ~7 dB, so a case that trains nothing shows.
INIT_POINTS = 3000
BASE = ["steps=100", f"init.target_points={INIT_POINTS}", "strategy.refine_every=1500", "strategy.reset_every=1000000",
        "strategy.max_gaussians=8000", "eval.ttr_steps=2", "eval.curve_every=15000"]
TRAINED_DB = 10.0  # above black renders (~7 dB on this room)
# Every learning rate of the Gaussians x 1000.
# Refinement and two opacity resets back on, over 300 steps so that a run recovers from them: the
# reset, then the size prune against the scene scale, is what once pruned all but 20 of 75k
# Gaussians at typical inverse priors (docs/decisions.md, "Scene scale and the prune floor").
RESETS = ["steps=300", "strategy.refine_every=500", "strategy.reset_every=6000"]
LR_1000 = ["optim.means_lr=0.16", "optim.means_lr_final=0.0016", "optim.scales_lr=5.0", "optim.quats_lr=1.0",
           "optim.opacities_lr=50.0", "optim.sh0_lr=2.5", "optim.shN_lr=0.125"]


class Rooms:
    """Tiny captures, synthesized once per catalogue run into a temporary folder."""

    def __init__(self) -> None:
        self.root = Path(tempfile.mkdtemp(prefix="lhgs_stability_"))
        self._made: dict[str, Path] = {}

    def capture(self, name: str, drift_factor: float = 1.0, level: str = "good", space: str = "depth") -> Path:
        if name not in self._made:
            from lhgs.synth import SynthConfig, generate
            from lhgs.synth.phone.prior_levels import with_prior_level

            cfg = dataclasses.replace(with_prior_level(SynthConfig(), level), width=48, height=36, frames=12, spp=1)
            cfg = dataclasses.replace(cfg, depth_prior=dataclasses.replace(cfg.depth_prior, space=space))
            cfg = dataclasses.replace(cfg, drift=dataclasses.replace(
                cfg.drift, translation_m_per_s=cfg.drift.translation_m_per_s * drift_factor,
                rotation_deg_per_s=cfg.drift.rotation_deg_per_s * drift_factor))
            base = generate("playroom", self.root / name, cfg)
            self._made[name] = base
        return self._made[name]

    def copy(self, name: str, source: str = "base") -> Path:
        target = self.root / "copies" / name
        shutil.copytree(self.capture(source), target)
        return target

    def close(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


def _train(capture: Path, method: str, out: Path, extra: list[str] = ()) -> dict:
    from lhgs.train.config import load_train_config
    from lhgs.train.run import run

    cfg = load_train_config(method, "smoke", BASE + list(extra))
    return run(capture, cfg, out, live=False)


def _finite_run(results: dict, keys=("psnr", "psnr_ttr", "ssim")) -> tuple[bool, str]:
    values = {k: results.get(k) for k in keys}
    ok = all(isinstance(v, float) and math.isfinite(v) for v in values.values())
    return ok, ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in values.items())


def _edit_images(capture: Path, frames: list[int], fn: Callable[[np.ndarray], np.ndarray]) -> None:
    meta = json.loads((capture / "transforms.json").read_text())
    for i in frames:
        path = capture / meta["frames"][i]["file_path"]
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float64)
        cv2.imwrite(str(path), np.clip(fn(image), 0, 255).astype(np.uint8))


def cases(rooms: Rooms) -> list[Case]:
    def run_case(name: str, module: str, expected: str, prepare: Callable[[], Path], method: str = "lighthousegs",
                 extra: list[str] = (), judge=None) -> Case:
        def check() -> Observation:
            capture = prepare()
            results = _train(capture, method, rooms.root / "runs" / name.replace(" ", "_"), extra)
            if judge is not None:
                return judge(results)
            ok, text = _finite_run(results)
            trained = ok and results["psnr"] > TRAINED_DB
            return Observation(f"run completed: {text}"
                               + ("" if trained else f" (not above {TRAINED_DB} dB: nothing trained)"),
                               results.get("psnr"), trained)

        return Case(name, module, expected, "test PSNR (dB)", check)

    def typical_inverse() -> Path:
        return rooms.capture("typical_inverse", level="typical", space="inverse")

    def gains() -> Path:
        cap = rooms.copy("gains")
        ids = Capture.load(cap).train_indices
        _edit_images(cap, ids[1:2], lambda im: im * 0.05)
        _edit_images(cap, ids[2:3], lambda im: im * 20.0)
        return cap

    def extremes() -> Path:
        cap = rooms.copy("extremes")
        ids = Capture.load(cap).train_indices
        _edit_images(cap, ids[:1], lambda im: im * 0 + 255)
        _edit_images(cap, ids[1:2], lambda im: im * 0)
        return cap

    def priors(kind: str) -> Callable[[], Path]:
        def make() -> Path:
            cap = rooms.copy(f"priors_{kind}")
            meta = json.loads((cap / "transforms.json").read_text())
            for f in meta["frames"][:3]:
                path = cap / f["prior_depth_file_path"]
                prior = np.load(path)
                value = {"zero": 0.0, "negative": -1.0, "huge": 1e30}[kind]
                prior[: prior.shape[0] // 2] = value
                np.save(path, prior.astype(np.float32))
            return cap
        return make

    return [
        run_case("exposure gains of 0.05 and 20", "tone", "a frame at each gain: the run trains (the affine tone and "
                 "the other views absorb them)", gains),
        run_case("saturated and black frames", "training", "finite run, scored", extremes),
        run_case("drift 10 times the default", "pose", "finite run, pose errors scored",
                 lambda: rooms.capture("drift10", drift_factor=10.0)),
        run_case("depth priors with zeros", "init", "finite run (invalid prior pixels skipped)", priors("zero")),
        run_case("depth priors with negative values", "init", "finite run (invalid prior pixels skipped)",
                 priors("negative")),
        run_case("depth priors of 1e30", "init", "finite run (the outlier pixels rejected)", priors("huge")),
        run_case("learning rate 1000 times the default", "training",
                 "finite throughout (Adam bounds each step by its lr, exp and sigmoid saturate): a collapsed but "
                 "finite run, no NaN in its results", lambda: rooms.capture("base"), method="3dgs", extra=LR_1000,
                 judge=_collapsed),
        Case("an infinite learning rate", "config", "rejected on load, naming the key", "-", _infinite_lr),
        Case("a learning rate of 1e30 on the scales", "training", "the NaN guard stops the run naming step and tensor",
             "step stopped at", lambda: _lr_guard(rooms)),
        run_case("typical inverse priors through 3DGS's resets, camera scene scale", "strategy",
                 "a defined outcome: the floor keeps a tenth of the initial set where the size prune against the "
                 "cameras' 0.24 m would take every Gaussian, and the run says so (its renders are black)",
                 typical_inverse, method="3dgs", extra=RESETS + ["scene_scale_rule=cameras"], judge=_floored),
        run_case("typical inverse priors through 3DGS's resets, points scene scale", "strategy",
                 "no collapse: the prune never reaches its floor, over half the initial points stay, a trained run",
                 typical_inverse, method="3dgs", extra=RESETS + ["scene_scale_rule=points"], judge=_not_collapsed),
        run_case("a prune that would take every Gaussian", "strategy",
                 "the floor keeps a tenth of the initial set, and the run says so (prune_floor_hits)",
                 lambda: rooms.capture("base"), method="3dgs",
                 extra=["strategy.prune_opa=0.49", "gaussians.opacity=0.02"], judge=_floored),
        run_case("every Gaussian pruned (floor off)", "strategy", "a defined outcome: all_pruned, black renders scored",
                 lambda: rooms.capture("base"), method="3dgs",
                 extra=["strategy.prune_opa=0.49", "gaussians.opacity=0.02", "strategy.prune_floor=0"],
                 judge=_all_pruned),
        run_case("a test view that sees nothing", "eval", "the empty render scored, finite",
                 lambda: _blind_test_view(rooms), method="3dgs", judge=_blind),
    ]


def _lr_guard(rooms: Rooms) -> Observation:
    from lhgs.train.guard import NonFiniteError

    try:
        _train(rooms.capture("base"), "3dgs", rooms.root / "runs" / "lr1000", ["optim.scales_lr=1e30"])
    except NonFiniteError as err:
        failed = json.loads((rooms.root / "runs" / "lr1000" / "FAILED.json").read_text())
        ok = failed.get("step") == err.step and not (rooms.root / "runs" / "lr1000" / "results.json").exists()
        return Observation(f"stopped: {err}; the run is marked failed, no results file", float(err.step), ok)
    return Observation("the run finished: the guard never fired", None, False)


def _infinite_lr() -> Observation:
    from lhgs.errors import ConfigError
    from lhgs.train.config import load_train_config

    try:
        load_train_config("3dgs", "smoke", ["optim.scales_lr=inf"])
    except ConfigError as err:
        # key and problem only: the source names the method and profile files by their paths
        return Observation(f"ConfigError: {err.key}: {err.problem}", None, err.key == "optim.scales_lr")
    return Observation("accepted", None, False)


def _collapsed(results: dict) -> Observation:
    ok, text = _finite_run(results)
    return Observation(f"finished finite: {text}", results.get("psnr"), ok)


def _all_pruned(results: dict) -> Observation:
    ok = (results.get("all_pruned") is True and results.get("n_gaussians") == 0
          and math.isfinite(results.get("psnr", math.nan)))
    return Observation(f"all_pruned {results.get('all_pruned')}, {results.get('n_gaussians')} Gaussians, "
                       f"psnr {results.get('psnr'):.2f} (black renders)", results.get("psnr"), ok)


def _not_collapsed(results: dict) -> Observation:
    n, hits, resets = results.get("n_gaussians") or 0, results.get("prune_floor_hits"), results.get("n_resets") or 0
    ok = (hits == 0 and n >= 0.5 * INIT_POINTS and resets > 0 and results.get("psnr", 0.0) > TRAINED_DB
          and math.isfinite(results.get("psnr", math.nan)))
    return Observation(f"{n} Gaussians after {resets} resets, floor hit {hits} times, psnr {results.get('psnr'):.2f}",
                       float(n), ok)


def _floored(results: dict) -> Observation:
    n, hits = results.get("n_gaussians") or 0, results.get("prune_floor_hits") or 0
    ok = results.get("all_pruned") is False and n > 0 and hits > 0 and math.isfinite(results.get("psnr", math.nan))
    return Observation(f"{n} Gaussians kept, floor hit {hits} times, psnr {results.get('psnr'):.2f}",
                       results.get("psnr"), ok)


def _blind(results: dict) -> Observation:
    scores = results["per_view"]["psnr"]  # in capture order: the first is the moved view
    blind = scores[0] if scores else None
    ok = blind is not None and math.isfinite(blind) and all(math.isfinite(v) for v in scores)
    return Observation(f"the blind view scored {blind:.2f} dB (its render is empty); every view finite", blind, ok)


def _blind_test_view(rooms: Rooms) -> Path:
    cap = rooms.copy("blind")
    meta = json.loads((cap / "transforms.json").read_text())
    test = next(i for i, f in enumerate(meta["frames"]) if f.get("split") == "test")
    pose = np.array(meta["frames"][test]["transform_matrix"])
    pose[:3, 3] += 1000.0 * pose[:3, 2]  # 1 km behind the camera, still looking away from the room
    meta["frames"][test]["transform_matrix"] = pose.tolist()
    (cap / "transforms.json").write_text(json.dumps(meta))
    return cap
