"""Scaffold-GS† on the model slot: the point-budget voxel edge, per-view decoding through the
shared renderer, the export to a 3DGS .ply, the anchor strategy's growing and pruning (with the
optimizer state kept in step), the composition check, and training end to end under the smoke
profile."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import Needs, render_views
from lhgs.context.setup import SetupContext
from lhgs.context.step import StepContext
from lhgs.errors import ConfigError
from lhgs.init.base import PointCloud
from lhgs.init.gaussians import init_gaussians
from lhgs.model.gaussians import OptimConfig
from lhgs.model.ply import read_gaussian_ply, write_gaussian_ply
from lhgs.model.scaffold import ScaffoldConfig, ScaffoldModel, voxel_anchors
from lhgs.registry import get as registry_get
from lhgs.strategy.anchor import AnchorStrategy
from lhgs.train.config import build_modules, load_train_config
from lhgs.train.run import run
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)


def test_budget_edge_is_the_finest_within_the_anchor_budget():
    points = np.random.default_rng(0).uniform(0, 1, size=(4000, 3))
    anchors, edge = voxel_anchors(points, 0.0, max_anchors=400)
    assert len(anchors) <= 400
    finer = np.unique(np.floor(points / (edge / 1.02)).astype(int), axis=0)
    assert len(finer) > 400  # 2 % finer breaks the budget
    # Every point lies in the voxel of some anchor.
    cells = {tuple(c) for c in np.floor(anchors / edge).astype(int)}
    assert all(tuple(c) in cells for c in np.floor(points / edge).astype(int))


def _scaffold(points: np.ndarray, **cfg) -> ScaffoldModel:
    start = init_gaussians(PointCloud(points.astype(np.float32), np.full_like(points, 0.5, dtype=np.float32)),
                           load_train_config("3dgs").gaussians)
    return ScaffoldConfig(**cfg).build(start, OptimConfig(), 1.0)


def _camera(z: float = -2.0) -> tuple[torch.Tensor, torch.Tensor]:
    viewmat = torch.eye(4)
    viewmat[2, 3] = -z  # camera at (0, 0, z) looking down +z
    K = torch.tensor([[40.0, 0, 24], [0, 40.0, 18], [0, 0, 1]])
    return viewmat, K


def test_build_matches_the_point_budget_and_renders_per_view():
    points = np.random.default_rng(1).uniform(-0.5, 0.5, size=(2000, 3))
    model = _scaffold(points)
    assert len(model) <= 2000 and model.n_anchors == len(model) // 10
    with torch.no_grad():
        for p in model.mlps.parameters():
            p.normal_(0, 0.5)
    v0, K = _camera(-2.0)
    v1, _ = _camera(-2.5)
    viewmats, Ks = torch.stack([v0, v1]), torch.stack([K, K])
    backend = registry_get("backend", "cpu")()
    both = render_views(model, viewmats, Ks, 48, 36, backend, 0, Needs(depth=True))
    assert both.image.shape == (2, 36, 48, 3) and len(both.meta["groups"]) == 2
    for c in range(2):
        one = render_views(model, viewmats[c:c + 1], Ks[c:c + 1], 48, 36, backend, 0, Needs(depth=True))
        torch.testing.assert_close(both.image[c], one.image[0])
        torch.testing.assert_close(both.depth[c], one.depth[0])
        assert one.meta["neural"].means.shape[0] == one.meta["means2d"].shape[1]
    assert both.image.abs().sum() > 0


def test_anchors_behind_or_far_outside_the_camera_are_not_decoded():
    model = ScaffoldModel(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -3.0], [50.0, 0.0, 1.0]]), 0.1)
    viewmat, K = _camera(-2.0)
    assert model.visible(viewmat, K, 48, 36).tolist() == [True, False, False]


def test_export_is_a_standard_ply_of_the_decoded_gaussians(tmp_path):
    model = _scaffold(np.random.default_rng(2).uniform(-0.5, 0.5, size=(500, 3)))
    centre = torch.tensor([0.0, 0.0, -2.0])
    raw = model.export_params(centre)
    decoded = model.decode(centre)
    write_gaussian_ply(tmp_path / "g.ply", raw)
    back = read_gaussian_ply(tmp_path / "g.ply")
    torch.testing.assert_close(back["means"], decoded.means.detach())
    torch.testing.assert_close(torch.exp(back["scales"]), decoded.scales.detach())
    torch.testing.assert_close(0.5 + 0.28209479177387814 * back["sh0"][:, 0], decoded.colors.detach())


def _ctx(model: ScaffoldModel, step: int, state: dict) -> StepContext:
    return StepContext(step=step, clock=Clock(30_000), model=model, frame_ids=torch.zeros(1, dtype=torch.long),
                       cameras=Cameras(torch.eye(4)[None], torch.eye(3)[None], 48, 36), train_cameras=None,
                       target=None, state=state, generator=torch.Generator().manual_seed(0))


def test_growing_adds_one_anchor_per_empty_cell_of_high_gradient_gaussians():
    strategy = AnchorStrategy()
    model = ScaffoldModel(np.array([[0.05, 0.05, 0.05]]), 0.1)
    k = model.cfg.n_offsets
    with torch.no_grad():
        model.params["log_scaling"].fill_(np.log(0.1))
        model.params["offsets"][0, 0] = torch.tensor([30.0, 0.0, 0.0])  # x 0.1 scaling: 3 m away
        # offset 1 stays on the anchor: its cell holds an anchor on every level
    state = strategy.initialize_state(SetupContext(scene_scale=1.0))
    state.update(opacity_accum=torch.ones(1), anchor_views=torch.ones(1),
                 grad_accum=torch.zeros(1, k), grad_views=torch.zeros(1, k))
    state["grad_accum"][0, :2] = 1.0 * 100  # mean gradient 1.0 over 100 views
    state["grad_views"][0, :2] = 100
    grown = strategy._grow(_ctx(model, 2000, state))
    # Offset 0 proposes one anchor on each level whose keep-draw passes (the grid edge shrinks from
    # 16 to 1 voxel, so each level's cell is empty); offset 1 never does.
    assert 1 <= grown <= 3 and model.n_anchors == 1 + grown
    far = model.anchors[1:]
    assert torch.all((far - torch.tensor([3.05, 0.05, 0.05])).abs().max(dim=1).values <= 0.1 * 16 / 2 + 1e-6)
    assert torch.all(model.offsets[1:] == 0) and torch.all(model.features[1:] == model.features[0])
    assert model.optimizers["features"].param_groups[0]["params"][0] is model.params["features"]
    assert state["grad_views"].shape == (model.n_anchors, k)
    assert torch.all(state["grad_views"][0, :2] == 0)  # counted Gaussians restart


def test_pruning_removes_transparent_anchors_seen_often_enough():
    strategy = AnchorStrategy()
    model = ScaffoldModel(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]), 0.1)
    model.features.grad = torch.ones_like(model.features)
    model.step()  # Adam moments exist for the rows
    k = model.cfg.n_offsets
    state = strategy.initialize_state(SetupContext(scene_scale=1.0))
    # Anchor 0: opaque; anchor 1: transparent and seen 100 views; anchor 2: transparent, seen twice.
    state.update(opacity_accum=torch.tensor([50.0, 0.1, 0.0]), anchor_views=torch.tensor([100.0, 100.0, 2.0]),
                 grad_accum=torch.zeros(3, k), grad_views=torch.zeros(3, k))
    moments = model.optimizers["features"].state[model.params["features"]]["exp_avg"].clone()
    assert strategy._prune(_ctx(model, 2000, state)) == 1
    torch.testing.assert_close(model.anchors, torch.tensor([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    kept = model.optimizers["features"].state[model.params["features"]]["exp_avg"]
    torch.testing.assert_close(kept, moments[[0, 2]])
    assert state["anchor_views"].tolist() == [0.0, 2.0]  # the counted anchor restarts, the other goes on


def test_the_composition_check_names_the_slot():
    with pytest.raises(ConfigError, match="strategy.*adc works on model gaussians"):
        load_train_config("scaffold_gs", "smoke", ["strategy.name=adc"])
    with pytest.raises(ConfigError, match="regularizer.flatness"):
        build_modules(load_train_config("scaffold_gs", "smoke", ["regularizer.flatness.weight=0.1"]))
    with pytest.raises(ConfigError, match="anchor works on model scaffold"):
        load_train_config("3dgs", "smoke", ["strategy.name=anchor"])


def test_scaffold_gs_trains_under_the_smoke_profile(tmp_path):
    capture = smoke_capture(tmp_path / "capture", frames=12, width=48, height=36)
    # A curve point every 10 steps: on this 12-frame 48x36 capture the test PSNR peaks by step 40
    # and then falls as the decoders fit the training views, so the first point is taken early.
    cfg = load_train_config("scaffold_gs", "smoke", ["init.target_points=3000", "eval.ttr_steps=2",
                                                     "eval.curve_every=1500"])
    results = run(capture, cfg, tmp_path / "run", live=False)
    assert results["ids"]["method"] == "scaffold_gs"
    assert np.isfinite(results["psnr"]) and np.isfinite(results["psnr_ttr"]) and results["n_gaussians"] > 0
    assert (tmp_path / "run" / "gaussians.ply").is_file()
    curve = (tmp_path / "run" / "curve.csv").read_text().splitlines()
    psnrs = [float(line.split(",")[-2]) for line in curve[1:]]
    assert psnrs[-1] > psnrs[0] + 1.0  # the decoders learn: test PSNR rises by more than 1 dB
