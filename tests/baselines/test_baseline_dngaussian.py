"""DNGaussian†'s defining mechanics: the global-local depth normalization against its closed
form (and its invariance to the prior's scale and shift), the margin L2, each depth pass's
gradient reaching only its own parameters, the shape / scale / opacity terms, growth gated by
opacity without a reset; and the method trains end to end under the smoke profile."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import RenderCall
from lhgs.context.step import Priors, StepContext
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.registry import get
from lhgs.regularizer.depth_patches import edge_aware_smoothness, margin_l2, normalized_patches, patches
from lhgs.regularizer.dn_depth import HardDepth, SoftDepth
from lhgs.regularizer.dn_shape import DNShape
from lhgs.train.config import build_modules, load_train_config
from lhgs.train.run import run
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)


def test_patches_and_their_normalization_in_closed_form():
    depth = torch.arange(36.0).reshape(6, 6)
    p = patches(depth, 3)  # 4 patches of 9 pixels, row-major inside each
    assert p.shape == (4, 9) and p[0].tolist() == [0, 1, 2, 6, 7, 8, 12, 13, 14]
    floor = 1e-2 * p.reshape(-1).std()
    local = normalized_patches(depth, 3, "local")
    torch.testing.assert_close(local[0], (p[0] - p[0].mean()) / (p[0].std() + floor))
    glob = normalized_patches(depth, 3, "global")
    torch.testing.assert_close(glob[3], (p[3] - p[3].mean()) / (depth.std() + floor))
    # The prior's unknown scale and shift do not matter (the floor scales with the map too).
    for scope in ("local", "global"):
        torch.testing.assert_close(normalized_patches(2.5 * depth + 7.0, 3, scope), normalized_patches(depth, 3, scope))


def test_margin_l2_ignores_small_errors():
    x, y = torch.tensor([0.0, 1.0, 2.0, 3.0]), torch.tensor([0.1, 1.0, 2.5, 5.0])
    assert margin_l2(x, y, 0.2).item() == pytest.approx((0.25 + 4.0) / 2)  # 0.1 and 0 are inside the margin
    assert margin_l2(x, x, 0.2).item() == 0.0


def test_edge_aware_smoothness_is_zero_on_flat_depth_and_weighted_by_guide_edges():
    flat = torch.full((4, 5), 2.0)
    assert edge_aware_smoothness(flat, torch.rand(4, 5)).item() == 0.0
    ramp = torch.arange(5.0)[None].repeat(4, 1)  # steps of 1 along x
    guide = torch.zeros(4, 5)
    # Uniform guide: every weight 1; 16 x-steps of 1 and 15 y-steps of 0 over 31 weights.
    assert edge_aware_smoothness(ramp, guide).item() == pytest.approx(16 / 31)


def gaussians(n: int = 200) -> GaussianModel:
    g = torch.Generator().manual_seed(0)
    params = {"means": torch.randn(n, 3, generator=g) * 0.3 + torch.tensor([0.0, 0.0, 2.0]),
              "quats": torch.randn(n, 4, generator=g), "scales": torch.full((n, 3), -3.0),
              "opacities": torch.zeros(n), "sh0": torch.rand(n, 1, 3, generator=g), "shN": torch.zeros(n, 15, 3)}
    return GaussianModel({k: torch.nn.Parameter(v) for k, v in params.items()}, OptimConfig(), 1.0, 3)


def depth_context(model: GaussianModel, step: int) -> StepContext:
    K = torch.tensor([[[20.0, 0, 16], [0, 20.0, 12], [0, 0, 1]]])
    view = torch.eye(4)[None]
    rerender = RenderCall(model, view, K, 32, 24, get("backend", "cpu")(), 0)
    prior = torch.linspace(1.0, 3.0, 32)[None, None].repeat(1, 24, 1)  # a ramp the render does not match
    cams = Cameras(view, K, 32, 24)
    return StepContext(step=step, clock=Clock(30000), model=model, frame_ids=torch.tensor([0]), cameras=cams,
                       train_cameras=cams, target=torch.zeros(1, 24, 32, 3), priors=Priors(depth=prior),
                       generator=torch.Generator().manual_seed(1), rerender=rerender)


@pytest.mark.parametrize("term,learns", [(HardDepth(), {"means"}), (SoftDepth(start=0), {"opacities"})])
def test_each_depth_pass_trains_only_its_parameters(term, learns):
    model = gaussians()
    loss = term.loss(depth_context(model, step=5000))
    assert loss.item() > 0
    loss.backward()
    got = {k for k, p in model.params.items() if p.grad is not None and p.grad.abs().max() > 0}
    assert got == learns


def test_the_soft_pass_waits_for_its_start():
    model = gaussians()
    loss = SoftDepth().loss(depth_context(model, step=500))  # before paper step 1000
    assert loss.item() == 0.0 and loss.requires_grad


def test_shape_scale_and_opacity_terms_in_closed_form():
    model = gaussians(4)
    with torch.no_grad():
        model.params["scales"].copy_(torch.log(torch.tensor([[0.1, 0.2, 0.4]] * 4)))
        model.params["opacities"].copy_(torch.logit(torch.tensor([0.1, 0.1, 0.5, 0.9])))
    ctx = depth_context(model, 0)
    shape, scale = 4.0, 0.16
    binar = 1.0 - (0.25 + 0.81) / 2 + 0.81  # o > 0.2: 0.5, 0.9; o < 0.2: 0.1, 0.1
    want = 1e-3 * shape + 1e-3 * scale + 1e-2 * binar
    assert DNShape().loss(ctx).item() == pytest.approx(want, rel=1e-5)


def test_growth_is_gated_by_opacity_and_there_is_no_reset():
    adc = build_modules(load_train_config("dngaussian", "cpu", [])).strategy
    assert type(adc).__name__ == "ADC" and adc.grow_min_opacity == 0.1 and adc.prune_opa == 0.01
    clock = Clock(2000)
    assert not any(clock.every(step, adc.reset_every) for step in range(1, 2001))


def test_the_opacity_gate_keeps_transparent_gaussians_from_growing():
    from lhgs.strategy.adc import ADC

    model = gaussians(4)
    with torch.no_grad():
        model.params["opacities"].copy_(torch.logit(torch.tensor([0.05, 0.5, 0.05, 0.5])))
        model.params["scales"].fill_(np.log(1e-3))  # small: growth clones
    state = {"scene_scale": 1.0, "grad2d": torch.ones(4), "count": torch.ones(4)}  # every gradient is high
    ctx = depth_context(model, 0)
    ctx.state = state
    cloned, split = ADC(grow_min_opacity=0.1)._grow(ctx)
    assert (cloned, split) == (2, 0) and len(model) == 6


def test_dngaussian_trains_under_the_smoke_profile(tmp_path):
    capture = smoke_capture(tmp_path / "capture", frames=12, width=48, height=36)
    cfg = load_train_config("dngaussian", "smoke", ["steps=30", "init.target_points=3000", "eval.ttr_steps=2"])
    results = run(capture, cfg, tmp_path / "run", live=False)
    assert results["ids"]["method"] == "dngaussian"
    assert np.isfinite(results["psnr"]) and results["n_gaussians"] > 0
