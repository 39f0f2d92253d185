"""GeoGaussian†'s defining mechanics, each against a closed form: its thin planar init, the
coplanarity and normal-consistency terms over planar neighbourhoods (and their normal gate),
tangent-plane clones; and the method trains end to end under the smoke profile."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import Render
from lhgs.context.step import StepContext
from lhgs.init.base import PointCloud
from lhgs.init.gaussians import init_gaussians
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.regularizer.coplanarity import Coplanarity
from lhgs.regularizer.normal_consistency import NormalConsistency
from lhgs.regularizer.planar_neighbours import _build
from lhgs.strategy.geometric import Geometric
from lhgs.train.config import load_train_config
from lhgs.train.run import run
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)

GEO = load_train_config("geogaussian", "smoke", []).gaussians


def test_thin_init_of_planar_points():
    # A 10 cm grid on the floor (normal +y), and one point off any plane.
    xs, zs = np.meshgrid(np.arange(4) * 0.1, np.arange(4) * 0.1)
    means = np.concatenate([np.stack([xs.ravel(), np.zeros(16), zs.ravel()], 1), [[5.0, 5.0, 5.0]]])
    normals = np.concatenate([np.tile([0.0, 1.0, 0.0], (16, 1)), [[np.nan] * 3]])
    points = PointCloud(means.astype(np.float32), np.full((17, 3), 0.8, np.float32), normals.astype(np.float32))
    g = init_gaussians(points, GEO)
    assert g.planar.tolist() == [True] * 16 + [False]
    # Interior grid point: its 3 nearest are at 0.1 m, so d^2 = 0.01 and the in-plane scale sqrt(d^2 / 2).
    assert g.scales[5, :2].tolist() == pytest.approx([math.sqrt(0.01 / 2)] * 2, rel=1e-5)
    assert g.scales[5, 2].item() == pytest.approx(1e-3)
    rot = GaussianModel.from_params(g, OptimConfig(), 1.0).quats[5]
    from lhgs.render.camera.covariance import quat_to_rotmat
    assert quat_to_rotmat(rot[None])[0][:, 2].abs().tolist() == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)
    assert torch.all(g.opacities == 0.4) and torch.all(g.sh0 == 0)
    # The isolated point: isotropic at its neighbour distance, as 3DGS.
    assert g.scales[16, 0] == g.scales[16, 1] == g.scales[16, 2]


def flat_model(offsets_m: list[float], tilt_deg: list[float]) -> GaussianModel:
    """Five planar Gaussians on the plane z = 0 in a 1 cm cross, normals +z tilted about x by ``tilt_deg``."""
    means = torch.tensor([[0, 0, 0], [0.01, 0, 0], [-0.01, 0, 0], [0, 0.01, 0], [0, -0.01, 0]], dtype=torch.float32)
    means[:, 2] = torch.tensor(offsets_m)
    half = torch.tensor(tilt_deg) * math.pi / 360.0
    quats = torch.stack([half.cos(), half.sin(), torch.zeros(5), torch.zeros(5)], 1)  # rotations about x
    params = {"means": means, "quats": quats, "scales": torch.log(torch.tensor([[0.01, 0.01, 0.001]] * 5)),
              "opacities": torch.zeros(5), "sh0": torch.zeros(5, 1, 3), "shN": torch.zeros(5, 15, 3)}
    return GaussianModel({k: torch.nn.Parameter(v) for k, v in params.items()}, OptimConfig(), 1.0, 3)


def context(model: GaussianModel) -> StepContext:
    meta = {"radii": torch.ones(1, len(model), 2, dtype=torch.int32)}  # every Gaussian visible
    cams = Cameras(torch.eye(4)[None], torch.eye(3)[None], 8, 8)
    render = Render(torch.zeros(1, 8, 8, 3), torch.zeros(1, 8, 8, 3), torch.ones(1, 8, 8, 1), None, None, meta)
    state = {"planar": torch.ones(len(model), dtype=torch.bool), "last_refine": None}
    return StepContext(step=0, clock=Clock(100), model=model, frame_ids=torch.tensor([0]), cameras=cams,
                       train_cameras=cams, target=torch.zeros(1, 8, 8, 3), render=render, state=state)


def test_coplanarity_is_the_variance_of_plane_offsets():
    assert Coplanarity().loss(context(flat_model([0.0] * 5, [0.0] * 5))).item() == pytest.approx(0.0, abs=1e-12)
    h = 0.002  # one Gaussian 2 mm off the plane: every neighbourhood holds offsets {0, 0, 0, 0, h}
    loss = Coplanarity().loss(context(flat_model([0.0, 0.0, 0.0, 0.0, h], [0.0] * 5)))
    assert loss.item() == pytest.approx(4 * h * h / 25, rel=1e-4)


def test_normal_consistency_is_one_minus_the_cosine():
    theta = 3.0  # inside the gate (1 - cos 3 deg = 0.0014 < 0.004)
    loss = NormalConsistency().loss(context(flat_model([0.0] * 5, [theta, 0.0, 0.0, 0.0, 0.0])))
    # The tilted centre sees 4 tilted-apart neighbours, each other centre one among its 4.
    assert loss.item() == pytest.approx(2 * (1 - math.cos(math.radians(theta))) / 5, rel=1e-4)


def test_neighbours_whose_normals_disagree_are_left_out():
    means = flat_model([0.0] * 5, [0.0] * 5).means.detach()
    normals = torch.tensor([[0.0, 0.0, 1.0]] * 5)
    centres, table = _build(means, normals, torch.ones(5, dtype=torch.bool), 4, 0.004)
    assert centres.tolist() == [0, 1, 2, 3, 4] and table.shape == (5, 4)
    normals[4] = torch.tensor([0.0, math.sin(math.radians(30)), math.cos(math.radians(30))])
    centres, _ = _build(means, normals, torch.ones(5, dtype=torch.bool), 4, 0.004)
    assert centres.tolist() == []  # every neighbourhood holds the 30-degree one
    assert _build(means, normals, torch.zeros(5, dtype=torch.bool), 4, 0.004)[0].numel() == 0


def test_planar_clones_land_in_the_tangent_plane():
    model = flat_model([0.0] * 5, [20.0, 0.0, 0.0, 0.0, 0.0])
    ctx = context(model)
    ctx.state["planar"] = torch.tensor([True, True, False, False, False])
    before = model.means.detach().clone()
    Geometric()._place_clones(ctx, torch.tensor([0, 2]))  # a planar and a non-planar "clone"
    moved = model.means.detach() - before
    normal0 = torch.tensor([0.0, -math.sin(math.radians(20)), math.cos(math.radians(20))])
    assert moved[0].norm() > 1e-4 and abs(float(moved[0] @ normal0)) < 1e-7
    assert torch.all(moved[1:] == 0)


def test_geogaussian_trains_under_the_smoke_profile(tmp_path):
    capture = smoke_capture(tmp_path / "capture", frames=12, width=48, height=36)
    cfg = load_train_config("geogaussian", "smoke", ["steps=30", "init.target_points=3000", "eval.ttr_steps=2"])
    results = run(capture, cfg, tmp_path / "run", live=False)
    assert results["ids"]["method"] == "geogaussian"
    assert np.isfinite(results["psnr"]) and np.isfinite(results["psnr_ttr"]) and results["n_gaussians"] > 0


def test_thin_gaussians_stay_on_the_walls_of_the_box_room(tmp_path):
    """GeoGaussian's own claim on the case it was built for: trained on a room of flat walls, its
    planar Gaussians stay thin and on their planes."""
    from lhgs.data.capture import Capture
    from lhgs.train.loop import train
    from tests.fixtures.analytic_room import box_distance, write_room

    capture = write_room(tmp_path / "box", n_frames=12, width=48, height=36)
    cfg = load_train_config("geogaussian", "smoke", ["steps=60", "init.target_points=3000"])
    trained = train(Capture.load(capture.root), cfg)
    planar = trained.strategy_state["planar"]
    assert planar.float().mean() > 0.8  # every wall point starts planar
    means = trained.model.means.detach()[planar].double().numpy()
    scales = trained.model.scales.detach()[planar]
    thin = scales.min(dim=1).values / scales.max(dim=1).values
    assert np.median(box_distance(means)) < 5e-3  # metres
    assert thin.median() < 0.1
