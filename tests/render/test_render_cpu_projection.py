"""The compiled CPU pinhole projection against the torch projection (its twin) and finite differences."""

from __future__ import annotations

import pytest
import torch

from lhgs.render.api import rasterize
from lhgs.render.camera.covariance import covariance_3d, quat_to_rotmat
from lhgs.render.camera.pinhole import project_pinhole, world_to_camera
from lhgs.render.cpu.projection import project_pinhole_cpu
from tests.fixtures.render_scenes import Scene, pinhole_Ks, random_scene, viewmat

W, H = 96, 72
NEAR_M, FAR_M, EPS2D = 0.01, 1e10, 0.3
OUTPUTS = ("means2d", "conics", "depths", "opacities")
PARAMS = ("means", "quats", "scales", "opacities", "viewmats")


def cameras(dtype=torch.float32):
    """Three cameras, one with an off-centre principal point (asymmetric frustum clamps)."""
    viewmats = torch.stack([viewmat(), viewmat(0.3, (0.2, -0.1, 0.3)), viewmat(-0.5, (0.0, 0.2, -0.5))]).to(dtype)
    Ks = pinhole_Ks(3, W, H, 80.0, dtype=dtype)
    Ks[1, 0, 2] += 7.0
    return viewmats, Ks


def torch_projection(means, quats, scales, opacities, viewmats, Ks, antialiased):
    means_c, covars_c = world_to_camera(means, covariance_3d(quat_to_rotmat(quats), scales), viewmats)
    return project_pinhole(means_c, covars_c, opacities, Ks, W, H, NEAR_M, FAR_M, EPS2D, antialiased)


def cpu_projection(means, quats, scales, opacities, viewmats, Ks, antialiased):
    return project_pinhole_cpu(means, quats, scales, opacities, viewmats, Ks, W, H, NEAR_M, FAR_M, EPS2D, antialiased)


def project_with_grads(project, scene: Scene, viewmats, Ks, antialiased, seed=3):
    """Projection outputs and the parameter gradients of a random linear loss on them.

    The opacity output is weighted only where the Gaussian is kept, as the raster (its
    only consumer) does: a culled entry's compensated opacity has no geometric gradient
    in the compiled projection (see the decisions doc).
    """
    leaves = [t.detach().clone().requires_grad_(True)
              for t in (scene.means, scene.quats, scene.scales, scene.opacities)]
    view = viewmats.clone().requires_grad_(True)
    proj = project(*leaves, view, Ks, antialiased)
    g = torch.Generator().manual_seed(seed)
    kept = (proj.radii > 0).any(-1)
    # Drawn in float32 for every dtype, so that a float64 run sees the same loss.
    weights = [torch.randn(getattr(proj, name).shape, generator=g).to(scene.means.dtype) for name in OUTPUTS]
    weights[3] = weights[3] * kept
    loss = sum((getattr(proj, name) * w).sum() for name, w in zip(OUTPUTS, weights))
    loss.backward()
    return proj, [t.grad for t in (*leaves, view)]


def assert_matches_twin(scene: Scene, viewmats, Ks, antialiased, min_kept=1, float32_noise=False):
    """Same culls, outputs within 1e-5 and gradients within 1e-4 of their tensor's scale.

    ``float32_noise``: stiff scenes, where float32 cancellation makes even the twin's own
    gradients inexact. The tolerance then also admits twice the twin's float32 error,
    measured against the twin in float64.
    """
    ours, our_grads = project_with_grads(cpu_projection, scene, viewmats, Ks, antialiased)
    twin, twin_grads = project_with_grads(torch_projection, scene, viewmats, Ks, antialiased)
    noise = [0.0] * len(PARAMS)
    if float32_noise:
        exact = Scene(*(t.double() for t in (scene.means, scene.quats, scene.scales, scene.opacities, scene.colors)))
        _, exact_grads = project_with_grads(torch_projection, exact, viewmats.double(), Ks.double(), antialiased)
        noise = [2 * float((a.double() - b).abs().max()) for a, b in zip(twin_grads, exact_grads)]
    assert torch.equal(ours.radii, twin.radii)
    assert int((ours.radii > 0).any(-1).sum()) >= min_kept
    for name in OUTPUTS:
        a, b = getattr(ours, name).detach(), getattr(twin, name).detach()
        assert torch.isfinite(a).all(), name
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5 * float(b.abs().max()),
                                   msg=lambda m, name=name: f"{name}: {m}")
    for name, a, b, floor in zip(PARAMS, our_grads, twin_grads, noise):
        assert torch.isfinite(a).all(), f"d/d{name}: non-finite values"
        err, scale = float((a - b).abs().max()), float(b.abs().max())
        assert err <= 1e-4 * scale + floor + 1e-12, f"d/d{name}: max error {err:.3g} vs scale {scale:.3g}"


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
@pytest.mark.parametrize("seed", [1, 2])
def test_matches_torch_projection_on_random_scenes(antialiased, seed):
    # Spread 3 m around 2-5 m depth: many Gaussians off-image, clamped Jacobians, culls.
    scene = random_scene(600, spread_m=3.0, seed=seed)
    viewmats, Ks = cameras()
    assert_matches_twin(scene, viewmats, Ks, antialiased, min_kept=300)


def test_off_image_cull_matches_twin_at_the_image_border():
    """Footprints that end just before, on, or just after the image edge: the compiled
    forward's early, conservative off-image test must never cull one that the full test keeps."""
    g = torch.Generator().manual_seed(8)
    n = 2000
    scene = random_scene(n, seed=8)
    scene.scales[:] = torch.exp(torch.empty(n, 1).uniform_(-7.0, 0.0, generator=g)) * torch.rand(n, 3, generator=g)
    z = scene.means[:, 2]
    radius_px = 3.33 * 80.0 * scene.scales.amax(-1) / z  # roughly the footprint's reach
    side = torch.randint(0, 4, (n,), generator=g)
    offset_px = radius_px * torch.empty(n).uniform_(-1.0, 3.0, generator=g)
    x_px = torch.where(side == 0, -offset_px, torch.where(side == 1, W + offset_px, torch.rand(n, generator=g) * W))
    y_px = torch.where(side == 2, -offset_px, torch.where(side == 3, H + offset_px, torch.rand(n, generator=g) * H))
    scene.means[:, 0] = (x_px - W / 2) * z / 80.0
    scene.means[:, 1] = (y_px - H / 2) * z / 80.0
    viewmats, Ks = cameras()
    ours = cpu_projection(scene.means, scene.quats, scene.scales, scene.opacities, viewmats[:1], Ks[:1], False)
    twin = torch_projection(scene.means, scene.quats, scene.scales, scene.opacities, viewmats[:1], Ks[:1], False)
    kept = (twin.radii > 0).any(-1)
    assert 0.2 * n < int(kept.sum()) < 0.9 * n
    assert torch.equal(ours.radii, twin.radii)


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
def test_float64_gradients_match_finite_differences(antialiased):
    """gradcheck of the hand-written backward, independent of the twin."""
    scene = random_scene(5, depth_m=(2.0, 3.0), spread_m=0.4, scale_m=(0.05, 0.2), seed=5, dtype=torch.float64)
    viewmats, Ks = (t[:2] for t in cameras(torch.float64))  # the two that see all five
    inputs = [t.clone().requires_grad_(True) for t in (scene.means, scene.quats, scene.scales, scene.opacities,
                                                       viewmats)]

    def project(means, quats, scales, opacities, view):
        proj = cpu_projection(means, quats, scales, opacities, view, Ks, antialiased)
        return proj.means2d, proj.conics, proj.depths, proj.opacities

    assert (cpu_projection(*[t.detach() for t in inputs], Ks, antialiased).radii > 0).all()
    assert torch.autograd.gradcheck(project, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)


# Cases where float32 cannot resolve the antialiasing compensation's gradient, in either
# version: 1000 m splats and a camera inside a splat have compensation 1 - 1e-6, so its
# derivative is the difference of nearly equal determinants.
FLOAT32_NOISY = ("scales_1e3", "camera_inside")


def stiff_scene(case: str) -> Scene:
    """Twelve Gaussians in front of the identity camera, one stiff property each case."""
    scene = random_scene(12, spread_m=0.8, seed=9)
    if case == "behind_and_near_plane":
        scene.means[:6, :2] = 0.0  # on the optical axis, so that only z decides
        scene.means[:6, 2] = torch.tensor([-1.0, 0.0, 0.5 * NEAR_M, NEAR_M, 2.0 * NEAR_M, 1e-3])
    elif case == "scale_ratio_1e-6":
        scene.scales[:, 2] = scene.scales[:, 0] * 1e-6
    elif case == "scales_1e-8":
        scene.scales[:] = 1e-8
    elif case == "scales_1e3":
        scene.scales[:] = 1e3
    elif case == "camera_inside":
        scene.means[:, :2] *= 0.05
        scene.means[:, 2] = 0.3
        scene.scales[:] = torch.tensor([2.0, 1.5, 3.0])
    elif case == "opacity_logits_50":
        scene.opacities[:] = torch.sigmoid(torch.tensor([50.0, -50.0])).repeat(6)
    return scene


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
@pytest.mark.parametrize(
    "case", ["behind_and_near_plane", "scale_ratio_1e-6", "scales_1e-8", "scales_1e3", "camera_inside",
             "opacity_logits_50"],
)
def test_stiff_inputs_are_finite_and_equal_to_twin(case, antialiased):
    viewmats, Ks = cameras()
    # Antialiasing compensates 1e-8 m splats down to opacity ~0: all culled, in both.
    min_kept = 0 if case == "scales_1e-8" and antialiased else 1
    assert_matches_twin(stiff_scene(case), viewmats[:1], Ks[:1], antialiased, min_kept, case in FLOAT32_NOISY)


def test_near_plane_and_behind_camera_are_culled():
    scene = stiff_scene("behind_and_near_plane")
    viewmats, Ks = cameras()
    proj = cpu_projection(scene.means, scene.quats, scene.scales, scene.opacities, viewmats[:1], Ks[:1], False)
    kept = (proj.radii[0, :6] > 0).any(-1)
    # z = -1, 0, near / 2 are culled; z = near (float32) is in range, as in the twin.
    assert kept[:3].tolist() == [False] * 3 and kept[3:5].all()
    assert (proj.means2d[0, :3] == 0).all() and (proj.depths[0, :3] == 0).all()


def test_backward_is_bitwise_deterministic_across_thread_counts():
    scene = random_scene(3000, spread_m=3.0, seed=4)
    viewmats, Ks = cameras()
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        _, single = project_with_grads(cpu_projection, scene, viewmats, Ks, True)
        torch.set_num_threads(2)
        _, double = project_with_grads(cpu_projection, scene, viewmats, Ks, True)
    finally:
        torch.set_num_threads(threads)
    for a, b in zip(single, double):
        assert torch.equal(a, b)


def test_rasterize_keeps_means2d_gradient_and_absgrad():
    scene = random_scene(200, seed=6)
    viewmats, Ks = cameras()
    image, alphas, meta = rasterize(*scene.leaves(), viewmats, Ks, W, H, backend="cpu", absgrad=True)
    (image.sum() + alphas.sum()).backward()
    grad, absgrad = meta["means2d"].grad, meta["means2d"].absgrad
    assert grad is not None and absgrad is not None and float(absgrad.abs().max()) > 0
    assert (grad.abs() <= absgrad * (1 + 1e-5) + 1e-7).all()


def test_rasterize_differentiates_intrinsics_through_the_torch_projection():
    scene = random_scene(200, seed=7)
    viewmats, Ks = cameras()
    Ks.requires_grad_(True)
    image, _, _ = rasterize(*scene.leaves(), viewmats, Ks, W, H, backend="cpu")
    image.sum().backward()
    assert Ks.grad is not None and float(Ks.grad[:, 0, 0].abs().min()) > 0


def test_bad_shapes_name_the_argument():
    scene = random_scene(4)
    viewmats, Ks = cameras()
    with pytest.raises(ValueError, match="quats"):
        cpu_projection(scene.means, scene.quats[:, :3], scene.scales, scene.opacities, viewmats, Ks, False)
    with pytest.raises(ValueError, match="Ks"):
        cpu_projection(scene.means, scene.quats, scene.scales, scene.opacities, viewmats, Ks[:2], False)
