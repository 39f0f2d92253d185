"""Training-step benchmark: one full step (render, losses, backward, optimizers, strategy) at
160x120 on the same Gaussians, against the renderer's own forward+backward, and the same step
on the torch backend, side by side in one session.

    pytest benchmarks/bench_train.py --benchmark-only

The capture is the built-in playroom at 160x120 (generated into a temporary folder); the
Gaussians are its plane scaffold downsampled to ``N_GAUSSIANS``. Each benchmark round is
``STEPS`` steps of the real loop (``lhgs.train.loop.train``); its per-stage seconds come from the
loop's stopwatch. A run of ``STEPS`` steps would map the paper's schedule onto itself (a refine
every step, a reset every four), which prunes the set within the round; so the strategy's
milestones are moved past the run: it accumulates its statistics every step, as in training,
and the count stays fixed. Refine events (one in seven steps under ``cpu``) are not in the
figure; a full ``cpu`` run's ``results.json`` (``stage_s``) has them amortised.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from lhgs.context.render import render_views
from lhgs.data.capture import Capture
from lhgs.data.scene_scale import from_cameras
from lhgs.data.views import load_scene
from lhgs.init.cache import load_or_run
from lhgs.init.gaussians import init_gaussians
from lhgs.model.gaussians import GaussianModel
from lhgs.synth import SynthConfig, generate
from lhgs.train.config import build_modules, load_train_config
from lhgs.train.loop import needs_of, train

N_GAUSSIANS = 50_000
# The cpu profile's growth cap, where a cpu run spends most of its steps: the renderer there is
# the floor of a run's time (2000 steps and test-time refinement's 600 renders).
CPU_CAP = 75_000
STEPS = 40
# Paper-clock milestones set to the end of the run: statistics every step, no refine, no reset.
NO_REFINE = ("refine_start", "refine_stop", "reset_every")


def bench_capture(folder: Path) -> Capture:
    """The built-in playroom at 160x120, 48 frames, generated under ``folder``."""
    return Capture.load(generate("playroom", folder, dataclasses.replace(SynthConfig(), frames=48)))


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return bench_capture(tmp_path_factory.mktemp("bench_train"))


def step_config(method: str, backend: str, steps: int, extra: tuple[str, ...] = (), n: int = N_GAUSSIANS):
    """``method``'s ``cpu`` profile on ``n`` Gaussians for ``steps`` steps, no refine events."""
    return load_train_config(method, "cpu", [
        f"steps={steps}", f"init.target_points={n}", f"strategy.max_gaussians={n}",
        f"backend.name=\"{backend}\"", "log_every=1000000", *(f"strategy.{k}=30000" for k in NO_REFINE), *extra,
    ])


# "sh0": the SH degree held at 0 all run (the table still holds degree 3, so the optimizers
# do the same work), as OpenSplat trains its first 1000 steps: the like-for-like step against it.
# "fused": every loss term with a compiled pass uses it; "visible": Adam only for the Gaussians in
# view (options, each decided by its own study).
VARIANTS = {"": (), "sh0": ("optim.sh_degree_interval=1000000",), "fused": ("fused_losses=true",),
            "visible": ("optim.visible_adam=true",), "fused+visible": ("fused_losses=true", "optim.visible_adam=true")}


@pytest.mark.parametrize("method,variant", [("3dgs", ""), ("lighthousegs", ""), ("3dgs", "sh0"), ("3dgs", "fused"),
                                            ("lighthousegs", "fused"), ("3dgs", "visible"), ("lighthousegs", "visible"),
                                            ("3dgs", "fused+visible"), ("lighthousegs", "fused+visible")])
def test_full_step_cpu(benchmark, capture, method, variant):
    cfg = step_config(method, "cpu", STEPS, VARIANTS[variant])
    trained = benchmark.pedantic(lambda: train(capture, cfg), rounds=3, iterations=1)
    benchmark.extra_info.update({f"{k}_ms_per_step": 1000 * v / STEPS for k, v in trained.stage_s.items()})
    benchmark.extra_info["ms_per_step"] = 1000 * trained.train_s / STEPS
    benchmark.extra_info["n_gaussians"] = len(trained.model)


def test_full_step_torch(benchmark, capture):
    steps = 3  # the torch twin takes seconds per step at 50k
    cfg = step_config("3dgs", "torch", steps)
    trained = benchmark.pedantic(lambda: train(capture, cfg), rounds=1, iterations=1)
    benchmark.extra_info["ms_per_step"] = 1000 * trained.train_s / steps
    benchmark.extra_info["n_gaussians"] = len(trained.model)


@pytest.mark.parametrize("n", [N_GAUSSIANS, CPU_CAP])
@pytest.mark.parametrize("channels", ["rgb", "lighthousegs"])
def test_renderer_fwd_bwd(benchmark, capture, channels, n):
    """The renderer alone on the same Gaussians (fused SH, raster, backward of a sum): colour only,
    or with the expected depth and camera normals that LighthouseGS's terms read; at the step
    benchmark's count and at the cpu profile's cap."""
    cfg = step_config("3dgs" if channels == "rgb" else "lighthousegs", "cpu", 1, n=n)
    modules = build_modules(cfg)
    needs = needs_of(modules)
    scene = load_scene(capture, 160, needs)
    init, _ = load_or_run(capture, modules.init)
    model = GaussianModel.from_params(init_gaussians(init.points, cfg.gaussians), cfg.optim,
                                      from_cameras(scene.train.cameras.viewmats))
    cams = scene.train.cameras

    def step():
        render = render_views(model, cams.viewmats[:1], cams.Ks[:1], cams.width, cams.height, modules.backend, 3, needs)
        loss = render.image.sum()
        if needs.depth:
            loss = loss + render.depth.sum() + render.normals.sum()
        loss.backward()
        model.zero_grad()

    benchmark.pedantic(step, rounds=20, iterations=1, warmup_rounds=2)
    benchmark.extra_info["n_gaussians"] = len(model)
