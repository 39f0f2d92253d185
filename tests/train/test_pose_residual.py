"""Residual pose refinement: a known camera-frame pose error is undone by optimising only the
residual through the CPU renderer; identity at start; the first frame held as the gauge."""

from __future__ import annotations

import math

import torch

from lhgs.context.render import render_views
from lhgs.init.gaussians import GaussianParams, rgb_to_sh
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.pose.residual import PoseResidual, ResidualPose
from lhgs.registry import build_config
from lhgs.render.camera.covariance import quat_to_rotmat
from tests.fixtures.train_scenes import one_thread  # noqa: F401  (module-wide autouse fixtures)

# A wide view (94 deg across, a phone's ultra-wide): the perspective of the slanted planes
# separates turns from shifts. At 56 deg (60 px) 200 steps still left 30 % of the shift.
W, H, FOCAL_PX = 64, 48, 30.0
CPU = build_config("backend", {"name": "cpu"})


def textured_scene(seed: int = 0) -> GaussianModel:
    """The inside of a box (back wall at z = 2.5 m, side walls at x = +-1.2 m, floor and ceiling
    at y = +-1 m) tiled with Gaussians ~10 cm apart, coloured by waves of 0.5-1 m period. A
    single fronto-parallel wall would let a small turn and a sideways shift trade for each other
    (their homographies differ only to second order); planes at many depths and slants tell
    them apart. Per-Gaussian random colours would make a texture of ~2 px period, whose L1 loss
    has a local minimum every texture period: smooth waves keep the basin wider than the offset."""
    g = torch.Generator().manual_seed(seed)
    u, v = torch.meshgrid(torch.linspace(-1.0, 1.0, 22), torch.linspace(-1.0, 1.0, 20), indexing="xy")
    u, v = u.flatten(), v.flatten()
    ones = torch.ones_like(u)
    depth = 1.5 + u  # 0.5 to 2.5 m
    planes = [
        torch.stack([1.2 * u, v, 2.5 * ones], 1),  # back wall
        torch.stack([-1.2 * ones, v, depth], 1), torch.stack([1.2 * ones, v, depth], 1),  # side walls
        torch.stack([1.2 * v, ones, depth], 1), torch.stack([1.2 * v, -ones, depth], 1),  # floor, ceiling
    ]
    # Jittered off the grid: Gaussians at exactly equal depths would swap their blending order
    # at a tiny turn, a jump in the image that no gradient sees.
    means = torch.cat(planes) + 0.02 * torch.randn(5 * len(u), 3, generator=g)
    n = len(means)
    freqs = 2 * math.pi * (1.0 + torch.rand(3, 3, generator=g))  # [channel, xyz] rad/m
    phases = 2 * math.pi * torch.rand(3, generator=g)
    rgb = (0.5 + 0.4 * torch.sin(means @ freqs.T + phases)).numpy()  # [N, 3]
    params = GaussianParams(
        means=means, quats=torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1), scales=torch.full((n, 3), 0.07),
        opacities=torch.full((n,), 0.9), sh0=torch.as_tensor(rgb_to_sh(rgb), dtype=torch.float32)[:, None],
        shN=torch.zeros(n, 0, 3),
    )
    return GaussianModel.from_params(params, OptimConfig(), scene_scale=1.0)


def Ks(C: int = 1) -> torch.Tensor:
    return torch.tensor([[FOCAL_PX, 0.0, W / 2], [0.0, FOCAL_PX, H / 2], [0.0, 0.0, 1.0]]).repeat(C, 1, 1)


def render(model: GaussianModel, viewmats: torch.Tensor) -> torch.Tensor:
    return render_views(model, viewmats, Ks(len(viewmats)), W, H, CPU, 0).image  # [C, H, W, 3]


def camera_delta(axis, angle_deg: float, translation_m) -> torch.Tensor:
    """[4, 4] camera-frame correction: a turn about unit ``axis``, then ``translation_m``."""
    axis = torch.nn.functional.normalize(torch.tensor(axis, dtype=torch.float32), dim=0)
    half = math.radians(angle_deg) / 2
    quat = torch.cat([torch.tensor([math.cos(half)]), math.sin(half) * axis])
    T = torch.eye(4)
    T[:3, :3] = quat_to_rotmat(quat[None])[0]
    T[:3, 3] = torch.tensor(translation_m)
    return T


def pose_error(viewmat: torch.Tensor, true: torch.Tensor) -> tuple[float, float]:
    """(rotation deg, translation m) of the camera-frame difference ``viewmat @ true^-1``."""
    diff = viewmat.double() @ torch.linalg.inv(true.double())
    cos = ((torch.trace(diff[:3, :3]) - 1) / 2).clamp(-1, 1)
    return math.degrees(float(torch.arccos(cos))), float(diff[:3, 3].norm())


def test_identity_at_start_gives_the_input_viewmats():
    viewmats = torch.stack([camera_delta([0.3, 1.0, -0.2], 20.0, [0.1, -0.4, 2.0]), torch.eye(4)])
    for hold_first in (True, False):
        out = PoseResidual(2, hold_first)(viewmats, torch.tensor([1, 0]))
        assert torch.equal(out, viewmats)


def test_known_pose_offset_is_recovered():
    model = textured_scene()
    true = camera_delta([0.2, 1.0, 0.1], 5.0, [0.05, -0.02, 0.03])[None]  # [1, 4, 4], no axis-aligned tilt
    with torch.no_grad():
        target = render(model, true)
    offset = camera_delta([0.4, 1.0, 0.2], 1.0, [0.015, -0.01, 0.008])  # ~1 deg, ~2 cm
    start = offset @ true
    start_rot, start_trans = pose_error(start[0], true[0])
    assert 0.9 < start_rot < 1.1 and 0.015 < start_trans < 0.025
    for p in model.params.values():
        p.requires_grad_(False)
    cfg = ResidualPose(hold_first=False)
    residual = cfg.build(1)
    steps = 150
    opt = cfg.optimizer(residual, steps)
    ids = torch.tensor([0])
    for _ in range(steps):
        loss = (render(model, residual(start, ids)) - target).abs().mean()
        loss.backward()
        opt.step()
        opt.zero_grad()
    with torch.no_grad():
        rot, trans = pose_error(residual(start, ids)[0], true[0])
    assert rot < 0.25 * start_rot, f"rotation error {rot:.3f} deg from {start_rot:.3f}"
    assert trans < 0.25 * start_trans, f"translation error {trans * 100:.2f} cm from {start_trans * 100:.2f}"


def test_first_frame_is_held_after_a_step():
    residual = PoseResidual(2, hold_first=True)
    cfg = ResidualPose()
    opt = cfg.optimizer(residual, 10)
    viewmats = torch.eye(4).repeat(2, 1, 1)
    ids = torch.tensor([0, 1])
    # A loss that pulls both frames' translations and rotations away from identity.
    out = residual(viewmats, ids)
    (out[:, :3, 3].sum() + out[:, 0, 1].sum()).backward()
    opt.step()
    deltas = residual.deltas(ids).detach()
    assert torch.equal(deltas[0], torch.eye(4))
    assert not torch.allclose(deltas[1], torch.eye(4))
    rows = residual.rows()
    assert (torch.equal(rows["quats"][0], torch.tensor([1.0, 0.0, 0.0, 0.0]))
            and torch.equal(rows["trans"][0], torch.zeros(3)))
