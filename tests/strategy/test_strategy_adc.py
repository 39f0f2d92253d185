"""The ``adc`` strategy: statistics, clone / split / prune decisions, the opacity reset and the
mapped milestones, on hand-made models; agreement with gsplat's DefaultStrategy; one pass
through the real renderer."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import Render
from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.errors import ConfigError
from lhgs.init.gaussians import GaussianParams
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.registry import build_config
from lhgs.render import rasterize
from lhgs.strategy.adc import ADC, SPLIT_SHRINK

W, H = 100, 60
PAPER = Clock(30_000)  # the paper clock itself: run step = paper step
HIGH, LOW = 1e-5, 1e-6  # pixel gradients: x 50 (W/2) in NDC = 5e-4 / 5e-5 against the 2e-4 threshold


def make_model(means, scales, opacities) -> GaussianModel:
    """Isotropic Gaussians (scales [N] metres), identity rotations, grey DC colour, SH degree 0."""
    n = len(means)
    params = GaussianParams(
        means=torch.tensor(means, dtype=torch.float32), quats=torch.tensor([[1.0, 0, 0, 0]]).repeat(n, 1),
        scales=torch.tensor(scales, dtype=torch.float32)[:, None].repeat(1, 3),
        opacities=torch.tensor(opacities, dtype=torch.float32), sh0=torch.zeros(n, 1, 3), shN=torch.zeros(n, 0, 3),
    )
    return GaussianModel.from_params(params, OptimConfig(), scene_scale=1.0)


def pinhole(C: int = 1, focal_px: float = 50.0) -> torch.Tensor:
    return torch.tensor([[focal_px, 0.0, W / 2], [0.0, focal_px, H / 2], [0.0, 0.0, 1.0]]).repeat(C, 1, 1)


def cameras(viewmats: torch.Tensor) -> Cameras:
    return Cameras(viewmats=viewmats, Ks=pinhole(len(viewmats)), width=W, height=H)


def fake_render(grads, visible=None, absgrads=None) -> Render:
    """A render whose meta holds 2D means with hand-set ``grads`` [C, N, 2] (pixels) and radii."""
    grads = torch.as_tensor(grads, dtype=torch.float32)
    C, N = grads.shape[:2]
    means2d = torch.zeros(C, N, 2, requires_grad=True)
    means2d.grad = grads
    if absgrads is not None:
        means2d.absgrad = torch.as_tensor(absgrads, dtype=torch.float32)
    visible = torch.ones(C, N, dtype=torch.bool) if visible is None else torch.as_tensor(visible)
    radii = torch.where(visible[..., None], 4, 0).repeat(1, 1, 2).to(torch.int32)
    blank = torch.zeros(C, 1, 1, 3)
    meta = {"means2d": means2d, "radii": radii, "width": W, "height": H, "n_cameras": C}
    return Render(image=blank, raw_image=blank, alphas=blank[..., :1], depth=None, normals=None, meta=meta)


def x_grads(values) -> list:
    """[1, N, 2] pixel gradients along x."""
    return [[[v, 0.0] for v in values]]


def make_ctx(model, step, render, state, clock=PAPER, train_cameras=None, seed=0) -> StepContext:
    view = cameras(torch.eye(4)[None])
    return StepContext(step=step, clock=clock, model=model, frame_ids=torch.tensor([0]), cameras=view,
                       train_cameras=train_cameras or view, target=torch.zeros(1, 1, 1, 3), render=render,
                       state=state, generator=torch.Generator().manual_seed(seed))


def post(strategy, model, state, step, grads, clock=PAPER, **kw) -> StepContext:
    ctx = make_ctx(model, step, fake_render(grads, **{k: v for k, v in kw.items() if k in ("visible", "absgrads")}),
                   state, clock, kw.get("train_cameras"))
    strategy.step_post_backward(ctx)
    return ctx


def test_statistics_are_ndc_gradient_norms_of_visible_views():
    model = make_model([[0, 0, 2]] * 3, [0.05] * 3, [0.5] * 3)
    state = ADC().initialize_state(SetupContext(scene_scale=1.0))
    g = [[[3e-6, 4e-6]] * 3, [[1e-6, -2e-6]] * 3]  # [C=2, N=3, 2]
    visible = [[True, True, False], [False, True, False]]
    post(ADC(), model, state, 1, g, visible=visible)
    to_ndc = torch.tensor([W / 2 * 2, H / 2 * 2])  # n_cameras = 2
    n0 = float((torch.tensor(g[0][0]) * to_ndc).norm())
    n1 = float((torch.tensor(g[1][0]) * to_ndc).norm())
    torch.testing.assert_close(state["grad2d"], torch.tensor([n0, n0 + n1, 0.0]))
    torch.testing.assert_close(state["count"], torch.tensor([1.0, 2.0, 0.0]))


def test_refine_clones_small_splits_large_prunes_transparent_keeps_low_gradient():
    # x positions name the Gaussians: 0 clone, 1 split, 2 transparent, 3 low gradient, 4 oversized.
    model = make_model([[i, 0.0, 2.0] for i in range(5)], [0.005, 0.05, 0.005, 0.005, 0.5],
                       [0.5, 0.5, 0.001, 0.5, 0.5])
    state = ADC().initialize_state(SetupContext(scene_scale=1.0))
    parent_quat = model.params["quats"][1].detach().clone()
    post(ADC(), model, state, 600, x_grads([HIGH, HIGH, LOW, LOW, LOW]))
    assert state["last_refine"] == {"step": 600, "cloned": 1, "split": 1, "pruned": 1}
    # Order after surgery: kept originals, the clone, then the split's two children.
    xs = model.means[:, 0].tolist()
    assert xs[:4] == [0.0, 3.0, 4.0, 0.0] and len(xs) == 6
    children = model.means[4:].detach()
    assert not torch.allclose(children[0], children[1])
    assert (children - torch.tensor([1.0, 0.0, 2.0])).norm(dim=1).max() < 0.05 * 6  # within 6 sigma
    torch.testing.assert_close(model.scales[4:], torch.full((2, 3), 0.05 / SPLIT_SHRINK))
    torch.testing.assert_close(model.params["quats"][4:].detach(), parent_quat.repeat(2, 1))
    # The oversized Gaussian survives: no opacity reset has happened yet.
    assert model.scales[2, 0].item() == pytest.approx(0.5)
    assert state["grad2d"].shape == (6,) and state["grad2d"].abs().sum() == 0 and state["count"].sum() == 0


def test_split_is_deterministic_given_the_generator():
    runs = []
    for _ in range(2):
        model = make_model([[0.0, 0.0, 2.0]], [0.05], [0.5])
        post(ADC(), model, ADC().initialize_state(SetupContext(scene_scale=1.0)), 600, x_grads([HIGH]))
        runs.append(model.means.detach().clone())
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)


def test_oversized_gaussians_are_pruned_only_after_the_first_reset():
    adc = ADC()
    for step, survives in ((2900, True), (3100, False)):
        model = make_model([[0, 0, 2], [1, 0, 2]], [0.5, 0.05], [0.5, 0.5])
        state = adc.initialize_state(SetupContext(scene_scale=1.0))
        post(adc, model, state, step, x_grads([LOW, LOW]))
        assert (len(model) == 2) == survives
        assert state["last_refine"]["pruned"] == (0 if survives else 1)


def test_oversize_is_relative_to_the_scene_scale():
    model = make_model([[0, 0, 2]], [0.5], [0.5])
    # 0.5 m < 0.1 x 10 m; also grow_scale3d x 10 = 0.1 m < 0.5 m
    state = ADC().initialize_state(SetupContext(scene_scale=10.0))
    post(ADC(), model, state, 3100, x_grads([LOW]))
    assert len(model) == 1


@pytest.mark.parametrize("absgrad", [False, True])
def test_absgrad_decides_by_the_absolute_gradient(absgrad):
    # Gaussian 0: high signed gradient, low absolute one; Gaussian 1 the reverse.
    model = make_model([[0, 0, 2], [1, 0, 2]], [0.005, 0.005], [0.5, 0.5])
    adc = ADC(absgrad=absgrad)
    state = adc.initialize_state(SetupContext(scene_scale=1.0))
    post(adc, model, state, 600, x_grads([HIGH, LOW]), absgrads=x_grads([LOW, HIGH]))
    assert state["last_refine"]["cloned"] == 1
    assert model.means[2, 0].item() == (1.0 if absgrad else 0.0)


def test_absgrad_without_a_renderer_absgrad_is_an_error():
    model = make_model([[0, 0, 2]], [0.005], [0.5])
    with pytest.raises(ValueError, match="absgrad"):
        post(ADC(absgrad=True), model, ADC().initialize_state(SetupContext(scene_scale=1.0)), 1, x_grads([HIGH]))


@pytest.mark.parametrize("synthetic, grown", [(False, 0), (True, 1), (None, 0)])
def test_the_synthetic_threshold_applies_on_synthetic_scenes(synthetic, grown):
    adc = ADC(grow_grad2d=8e-4, grow_grad2d_synthetic=4e-4)
    model = make_model([[0, 0, 2]], [0.005], [0.5])
    state = adc.initialize_state(SetupContext(scene_scale=1.0))
    if synthetic is not None:
        state["synthetic"] = synthetic
    post(adc, model, state, 600, x_grads([6e-4 / (W / 2)]))  # 6e-4 in NDC
    assert state["last_refine"]["cloned"] == grown


def test_the_opacity_reset_fires_on_the_mapped_step_and_not_after_refine_stop():
    adc, clock = ADC(), Clock(3000)  # reset every 300 steps, stop at 1500
    model = make_model([[0, 0, 2], [1, 0, 2]], [0.005, 0.005], [0.9, 0.006])
    state = adc.initialize_state(SetupContext(scene_scale=1.0))
    for step in range(1, 300):
        post(adc, model, state, step, x_grads([LOW, LOW]), clock)
    torch.testing.assert_close(model.opacities, torch.tensor([0.9, 0.006]))
    post(adc, model, state, 300, x_grads([LOW, LOW]), clock)
    torch.testing.assert_close(model.opacities, torch.tensor([0.01, 0.006]))  # clamped, not raised
    assert state["n_resets"] == 1
    # Resets on the interval until refine stops, none after.
    late = make_model([[0, 0, 2]], [0.005], [0.9])
    late_state = adc.initialize_state(SetupContext(scene_scale=1.0))
    post(adc, late, late_state, 1800, x_grads([LOW]), clock)
    assert late.opacities.item() == pytest.approx(0.9) and late_state["n_resets"] == 0
    post(adc, late, late_state, 1200, x_grads([LOW]), clock)
    assert late.opacities.item() == pytest.approx(0.01) and late_state["n_resets"] == 1


def test_refine_milestones_follow_the_clock():
    adc, clock = ADC(), Clock(3000)  # paper 500 / 100 / 15000 -> run 50 / 10 / 1500
    model = make_model([[0, 0, 2]], [0.005], [0.5])
    state = adc.initialize_state(SetupContext(scene_scale=1.0))
    refined = []
    for step in range(0, 1600):
        post(adc, model, state, step, x_grads([LOW]), clock)
        if state["count"].item() == 0:  # a refine zeroes the statistics it just used
            refined.append(step)
    assert refined == list(range(60, 1500, 10))
    assert state["count"].item() == 9  # steps 1491..1499; nothing accumulates from 1500 on
    assert state["last_refine"]["step"] == 1490


def test_pruning_everything_leaves_an_empty_model_without_error():
    model = make_model([[0, 0, 2], [1, 0, 2]], [0.005, 0.5], [0.001, 0.002])
    state = ADC().initialize_state(SetupContext(scene_scale=1.0))
    post(ADC(), model, state, 3000, x_grads([LOW, LOW]))  # a refine and a reset step
    assert len(model) == 0 and state["last_refine"]["pruned"] == 2 and state["n_resets"] == 1
    assert state["grad2d"].shape == (0,)


def test_pre_backward_needs_2d_means_with_grad():
    model = make_model([[0, 0, 2]], [0.005], [0.5])
    render = fake_render(x_grads([LOW]))
    ADC().step_pre_backward(make_ctx(model, 1, render, {}))
    render.meta["means2d"] = torch.zeros(1, 1, 2)
    with pytest.raises(ValueError, match="means2d"):
        ADC().step_pre_backward(make_ctx(model, 1, render, {}))


def test_config_loads_strictly_and_validates():
    cfg = build_config("strategy", {"name": "adc", "grow_grad2d": 8e-4, "grow_grad2d_synthetic": 4e-4, "absgrad": True})
    assert isinstance(cfg, ADC) and cfg.grow_grad2d_synthetic == 4e-4 and cfg.absgrad
    with pytest.raises(ConfigError, match="grow_grad"):
        build_config("strategy", {"name": "adc", "grow_grad": 1e-4})
    with pytest.raises(ConfigError, match="prune_opa"):
        build_config("strategy", {"name": "adc", "prune_opa": 0.6})
    with pytest.raises(ConfigError, match="refine_stop"):
        build_config("strategy", {"name": "adc", "refine_stop": 100})


def test_grow_and_prune_agree_with_gsplat_default_strategy():
    strategy_mod = pytest.importorskip("gsplat.strategy", reason="gsplat is not importable")
    g = torch.Generator().manual_seed(3)
    n = 200
    scales = 10 ** (-3 + 2.5 * torch.rand(n, generator=g))  # 1 mm to 0.3 m: clone, split and oversized
    opacities = torch.rand(n, generator=g) * 0.02  # some below prune_opa
    model = make_model((torch.rand(n, 3, generator=g) * 2).tolist(), scales.tolist(), opacities.tolist())
    ref_params = {k: torch.nn.Parameter(v.detach().clone()) for k, v in model.params.items()}
    ref_opts = {k: torch.optim.Adam([p]) for k, p in ref_params.items()}
    grads = torch.randn(2, n, 2, generator=g) * 4e-6
    visible = torch.rand(2, n, generator=g) > 0.3
    ours = ADC()
    state = ours.initialize_state(SetupContext(scene_scale=1.0))
    ctx = post(ours, model, state, 3100, grads, visible=visible)
    ref = strategy_mod.DefaultStrategy()
    ref_state = ref.initialize_state(1.0)  # gsplat's protocol: the scene scale
    info = dict(ctx.render.meta, gaussian_ids=None)
    ref.step_post_backward(ref_params, ref_opts, ref_state, 3100, info)
    rec = state["last_refine"]
    assert rec["cloned"] > 0 and rec["split"] > 0 and rec["pruned"] > 0
    assert len(model) == len(ref_params["means"])
    for name in ("quats", "scales", "opacities", "sh0"):
        torch.testing.assert_close(model.params[name].detach(), ref_params[name].detach())
    # Split children's means are random draws; every other row matches.
    n_children = 2 * rec["split"]
    torch.testing.assert_close(model.means[:-n_children].detach(), ref_params["means"][:-n_children].detach())


def test_statistics_through_the_real_renderer_cover_exactly_the_visible_gaussians():
    # Two Gaussians in view, one behind the camera, one far outside the image.
    model = make_model([[0.0, 0.0, 2.0], [0.3, -0.2, 3.0], [0.0, 0.0, -2.0], [10.0, 0.0, 2.0]], [0.1] * 4, [0.8] * 4)
    model.params["sh0"].data[:, 0] = torch.tensor([1.0, 0.5, 0.2])
    viewmats, Ks = torch.eye(4)[None], pinhole()
    image, _, meta = rasterize(model.means, model.quats, model.scales, model.opacities, model.colors, viewmats, Ks,
                               W, H, sh_degree=0, backend="torch")
    render = Render(image=image, raw_image=image, alphas=image[..., :1], depth=None, normals=None, meta=meta)
    ctx = make_ctx(model, 1, render, ADC().initialize_state(SetupContext(scene_scale=1.0)))
    ADC().step_pre_backward(ctx)
    (image - torch.full_like(image, 0.3)).abs().mean().backward()
    ADC().step_post_backward(ctx)
    visible = (meta["radii"] > 0).all(dim=-1)[0]
    assert visible.tolist() == [True, True, False, False]
    stats = ctx.state
    assert (stats["grad2d"][visible] > 0).all() and (stats["grad2d"][~visible] == 0).all()
    torch.testing.assert_close(stats["count"], visible.float())
    expected = (meta["means2d"].grad[0] * torch.tensor([W / 2, H / 2])).norm(dim=-1) * visible
    torch.testing.assert_close(stats["grad2d"], expected)
    assert not math.isnan(float(stats["grad2d"].sum()))


def test_a_prune_stops_at_the_floor_keeping_the_most_opaque():
    # Ten transparent Gaussians (all prune candidates) of an initial ten: a floor of 0.3 keeps the
    # three most opaque and counts the hit; without a floor all ten go.
    opacities = [0.001 * (i + 1) / 10 for i in range(10)]  # every one below prune_opa = 0.005
    floored = ADC(prune_floor=0.3)
    model = make_model([[i, 0.0, 2.0] for i in range(10)], [0.005] * 10, opacities)
    state = floored.initialize_state(SetupContext(scene_scale=1.0, n_gaussians=10))
    post(floored, model, state, 600, x_grads([LOW] * 10))
    assert state["last_refine"]["pruned"] == 7 and sorted(model.means[:, 0].tolist()) == [7.0, 8.0, 9.0]
    assert floored.summary(state)["prune_floor_hits"] == 1
    # At the floor, the next prune removes nothing and counts again.
    post(floored, model, state, 700, x_grads([LOW] * 3))
    assert len(model) == 3 and floored.summary(state)["prune_floor_hits"] == 2
    bare = ADC(prune_floor=0.0)
    model = make_model([[i, 0.0, 2.0] for i in range(10)], [0.005] * 10, opacities)
    state = bare.initialize_state(SetupContext(scene_scale=1.0, n_gaussians=10))
    post(bare, model, state, 600, x_grads([LOW] * 10))
    assert len(model) == 0 and bare.summary(state)["prune_floor_hits"] == 0
