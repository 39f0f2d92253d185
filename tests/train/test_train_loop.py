"""The training loop on a tiny rendered capture: test PSNR rises, the NaN guard names the step
and the tensor, the torch backend trains like the compiled CPU one, the opacity reset fires,
and a run that prunes every Gaussian ends as a defined outcome."""

from __future__ import annotations

import json

import pytest
import torch

from lhgs.context.clock import Clock
from lhgs.context.render import Needs, render_views
from lhgs.data.capture import Capture
from lhgs.data.scene_scale import from_cameras
from lhgs.data.views import load_scene
from lhgs.eval.metrics.image_metrics import psnr
from lhgs.init.cache import load_or_run
from lhgs.init.gaussians import init_gaussians
from lhgs.model.gaussians import GaussianModel
from lhgs.registry import build_config
from lhgs.train import loop
from lhgs.train.config import build_modules, load_train_config
from lhgs.train.guard import NonFiniteError
from lhgs.train.loop import train
from lhgs.train.run import run
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)

# Smoke profile, a 3k-point scaffold, the compiled CPU kernel: a step takes milliseconds.
BASE = ["init.target_points=3000", "backend.name=cpu"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Capture:
    # Ideal: true poses and one exposure, so the device poses the loop trains from are right and
    # a test view's error measures the model alone.
    return Capture.load(smoke_capture(tmp_path_factory.mktemp("capture"), frames=12, width=48, height=36, ideal=True))


def render_test_views(model: GaussianModel, views, backend) -> torch.Tensor:
    """[T, H, W, 3] renders of the test views from their device poses, at the model's full SH degree."""
    cams = views.cameras
    with torch.no_grad():
        return torch.cat([
            render_views(model, cams.viewmats[k:k + 1], cams.Ks[k:k + 1], cams.width, cams.height, backend,
                         model.sh_degree).image.clamp(0, 1)
            for k in range(len(cams))
        ])


def mean_psnr(images: torch.Tensor, targets: torch.Tensor) -> float:
    return sum(psnr(a, b) for a, b in zip(images, targets)) / len(images)


def initial_model(capture: Capture, cfg) -> GaussianModel:
    """The model the loop starts from (same init, cache and scene scale)."""
    scene = load_scene(capture, cfg.data.max_width, Needs())
    init, _ = load_or_run(capture, build_modules(cfg).init)
    return GaussianModel.from_params(init_gaussians(init.points, cfg.gaussians), cfg.optim,
                                     from_cameras(scene.train.cameras.viewmats))


def test_training_raises_test_psnr(capture):
    # Densification off: at 100 steps the smoke schedule would refine on every step and reset the
    # opacities every 10, faster than they grow back (measured: ~7 dB, below the init; adc is
    # tested on its own). This test is about the loop's optimisation.
    cfg = load_train_config("3dgs", "smoke", BASE + ["steps=100", "strategy.name=off"])
    trained = train(capture, cfg)
    start = initial_model(capture, cfg)
    assert trained.steps_done == 100 and len(trained.model) == len(start)
    test, backend = trained.scene.test, trained.backend
    before = mean_psnr(render_test_views(start, test, backend), test.images)
    after = mean_psnr(render_test_views(trained.model, test, backend), test.images)
    # Floors: the initial render (opacity 0.1 everywhere, so too dark: ~14 dB here), and the image
    # of the training views' mean colour, which a model that learned nothing view-specific would
    # not beat (~23 dB: the playroom is mostly flat walls). Measured: ~25 dB after 100 steps.
    mean_colour = trained.scene.train.images.mean(dim=(0, 1, 2))
    constant = mean_psnr(mean_colour.expand_as(test.images), test.images)
    assert after > before + 5.0, (before, after)
    assert after > constant, (constant, after)


def test_huge_learning_rate_stops_with_the_step_and_tensor(capture):
    # 1e6 x the scale lr: after the first Adam step the log-scales are +-5000 and exp overflows.
    cfg = load_train_config("3dgs", "smoke", BASE + ["steps=5", "optim.scales_lr=5e3"])
    with pytest.raises(NonFiniteError) as err:
        train(capture, cfg)
    assert (err.value.step, err.value.tensor) == (1, "scales")
    assert "step 1" in str(err.value) and "scales" in str(err.value)


def test_poisoned_parameter_stops_at_step_zero(capture, monkeypatch):
    def poisoned(points, cfg):
        params = init_gaussians(points, cfg)
        params.sh0[0, 0, 1] = float("nan")
        return params

    monkeypatch.setattr(loop, "init_gaussians", poisoned)
    with pytest.raises(NonFiniteError) as err:
        train(capture, load_train_config("3dgs", "smoke", BASE + ["steps=5"]))
    assert (err.value.step, err.value.tensor) == (0, "params.sh0")


def train_both(capture: Capture, overrides: list[str]) -> dict:
    return {name: train(capture, load_train_config("3dgs", "smoke",
                                                   ["init.target_points=3000", f"backend.name={name}"] + overrides))
            for name in ("cpu", "torch")}


@pytest.fixture(scope="module")
def three_step_runs(capture):
    # Three steps take in a split and an opacity reset (both on step 1 of the mapped schedule)
    # and a step on the split model: the paper's clock, not the smoke profile's re-timed one.
    return train_both(capture, ["steps=3", "strategy.refine_every=100", "strategy.reset_every=3000"])


def max_image_difference(runs: dict) -> float:
    cpu, ref = runs["cpu"], runs["torch"]
    assert len(cpu.model) == len(ref.model) > 3000  # both split, alike
    return float((render_test_views(cpu.model, cpu.scene.test, cpu.backend)
                  - render_test_views(ref.model, ref.scene.test, ref.backend)).abs().max())


def test_backends_render_one_model_alike(three_step_runs):
    trained = three_step_runs["cpu"]
    images = [render_test_views(trained.model, trained.scene.test, build_config("backend", {"name": name}))
              for name in ("cpu", "torch")]
    assert (images[0] - images[1]).abs().max() < 1e-5  # measured: 2e-8


@pytest.mark.xfail(strict=True, reason=(
    "an isotropic Gaussian's rotation gets a round-off gradient (~1e-11, of either sign per "
    "backend), which Adam with eps 1e-15 turns into a full 1e-3 step; the split samples its "
    "children through that rotation, so they land ~1.5 mm apart: ~2e-3 in the images"))
def test_torch_backend_trains_like_cpu(three_step_runs):
    assert max_image_difference(three_step_runs) < 1e-5


def test_torch_backend_trains_like_cpu_with_fixed_rotations(capture):
    # The xfail above without its one cause: every other gradient, Adam step, split and reset
    # must agree between the backends (measured: 2e-8).
    assert max_image_difference(train_both(capture, ["steps=3", "optim.quats_lr=1e-9"])) < 1e-5


def test_opacity_reset_fires(three_step_runs):
    state = three_step_runs["cpu"].strategy_state
    # At 3 steps the paper's reset interval of 3000 maps to 1 step and refine_stop to step 2:
    # one reset, on step 1, after that step's refine.
    clock = Clock(3)
    assert clock.interval(3000) == 1 and clock.at(15000) == 2
    assert state["n_resets"] == 1
    assert state["last_refine"]["step"] == 1 and state["last_refine"]["split"] > 0


def test_all_pruned_is_a_defined_outcome(capture, tmp_path):
    # Every Gaussian starts at opacity 0.1, below a prune threshold of 0.4: the first refine
    # (step 1) removes them all and the loop stops before step 2.
    overrides = BASE + ["steps=6", "strategy.prune_opa=0.4", "strategy.prune_floor=0", "eval.ttr_steps=2"]
    results = run(capture.root, load_train_config("3dgs", "smoke", overrides), tmp_path / "run", overrides, live=False)
    assert results["all_pruned"] is True and results["n_gaussians"] == 0 and results["steps"] == 2
    assert json.loads((tmp_path / "run" / "results.json").read_text())["all_pruned"] is True
    assert (tmp_path / "run" / "DONE").exists() and not (tmp_path / "run" / "FAILED.json").exists()


def test_resource_limits_stop_the_run_with_a_clear_error(capture):
    from lhgs.train.limits import ResourceLimitError

    with pytest.raises(ResourceLimitError, match="step 0: gaussians .* exceeds the limit 10 .*limits.max_gaussians"):
        train(capture, load_train_config("3dgs", "smoke", BASE + ["steps=5", "limits.max_gaussians=10"]))
    with pytest.raises(ResourceLimitError, match="step 0: memory mb .* exceeds the limit 1 "):
        train(capture, load_train_config("3dgs", "smoke", BASE + ["steps=5", "limits.max_memory_mb=1"]))


def test_an_init_with_its_own_poses_moves_the_test_views_too(capture, monkeypatch):
    import dataclasses

    import numpy as np

    real = loop.load_or_run

    def with_poses(cap, config):
        result, hit = real(cap, config)
        shifted = cap.viewmats().copy()
        shifted[:, :3, 3] += np.array([0.01, 0.0, 0.0])  # the init's own frame, 1 cm off
        return dataclasses.replace(result, viewmats=shifted), hit

    monkeypatch.setattr(loop, "load_or_run", with_poses)
    trained = train(capture, load_train_config("3dgs", "smoke", BASE + ["steps=2"]))
    for views in (trained.scene.train, trained.scene.test):
        want = capture.viewmats(views.frame_ids)
        want[:, :3, 3] += np.array([0.01, 0.0, 0.0])
        np.testing.assert_allclose(views.cameras.viewmats.numpy(), want, atol=1e-6)
