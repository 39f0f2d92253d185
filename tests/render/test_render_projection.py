"""Pinhole projection against gsplat's pure-PyTorch reference, plus its own closed forms."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.render.camera.covariance import covariance_3d, quat_to_rotmat
from lhgs.render.camera.pinhole import project_pinhole, world_to_camera
from tests.fixtures.render_scenes import pinhole_Ks, random_scene, viewmat

torch_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat (pure-PyTorch reference) is not importable")

W, H = 96, 72


def _cameras():
    viewmats = torch.stack([viewmat(), viewmat(0.3, (0.2, -0.1, 0.3)), viewmat(-0.5, (0.0, 0.2, -0.5))])
    Ks = pinhole_Ks(3, W, H, 80.0)
    Ks[1, 0, 2] += 7.0  # off-centre principal point: asymmetric frustum limits
    return viewmats, Ks


def _project(scene, viewmats, Ks, eps2d=0.3, antialiased=False):
    covars = covariance_3d(quat_to_rotmat(scene.quats), scene.scales)
    means_c, covars_c = world_to_camera(scene.means, covars, viewmats)
    return project_pinhole(means_c, covars_c, scene.opacities, Ks, W, H, 0.01, 1e10, eps2d, antialiased), covars


def test_means2d_conics_depths_match_gsplat_reference():
    scene = random_scene(400, spread_m=3.0, seed=1)  # many Gaussians outside the frustum: clamped Jacobians
    viewmats, Ks = _cameras()
    ours, covars = _project(scene, viewmats, Ks)
    radii, means2d, depths, conics, _ = torch_impl._fully_fused_projection(scene.means, covars, viewmats, Ks, W, H, 0.3)
    both = (ours.radii > 0).all(-1) & (radii > 0).all(-1)
    assert both.sum() > 300
    torch.testing.assert_close(ours.means2d[both], means2d[both], rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(ours.conics[both], conics[both], rtol=1e-4, atol=1e-7)
    torch.testing.assert_close(ours.depths[both], depths[both])


def test_radii_follow_the_opacity_aware_rule():
    """The reference always uses 3.33 sigma; gsplat's CUDA kernel (and ours) uses
    min(3.33, sqrt(2 ln(255 opacity))) sigma, so radii are checked in closed form from the
    reference's own conics and cull decisions."""
    scene = random_scene(400, spread_m=3.0, seed=2)
    viewmats, Ks = _cameras()
    ours, covars = _project(scene, viewmats, Ks)
    ref_radii, ref_means2d, _, ref_conics, _ = torch_impl._fully_fused_projection(scene.means, covars, viewmats, Ks, W,
                                                                                  H, 0.3)
    a, b, c = ref_conics.double().unbind(-1)
    det = a * c - b * b
    var = torch.stack([c / det, a / det], dim=-1)  # diagonal of the dilated 2D covariance
    extend = torch.sqrt(2 * torch.log(scene.opacities.double() * 255)).clamp(max=3.33)
    expected = torch.ceil(extend[None, :, None] * var.sqrt())
    both = (ours.radii > 0).all(-1) & (ref_radii > 0).all(-1)
    exact = ((extend[None, :, None] * var.sqrt()) % 1 > 1e-3).all(-1) & both  # away from ceil() jumps
    assert torch.equal(ours.radii[exact].double(), expected[exact])
    assert ((ours.radii <= ref_radii) | ~both[..., None]).all()
    # where only the reference keeps a Gaussian, the smaller radius puts it off the image
    only_ref = (ref_radii > 0).all(-1) & ~(ours.radii > 0).all(-1)
    m, r = ref_means2d[only_ref].double(), expected[only_ref]
    off_image = ((m[:, 0] + r[:, 0] <= 0) | (m[:, 0] - r[:, 0] >= W)
                 | (m[:, 1] + r[:, 1] <= 0) | (m[:, 1] - r[:, 1] >= H))
    assert only_ref.any() and off_image.all()


def test_antialiased_compensation_matches_gsplat_reference():
    scene = random_scene(100, scale_m=(0.001, 0.01), seed=4)  # sub-pixel splats: strong compensation
    viewmats, Ks = _cameras()
    ours, covars = _project(scene, viewmats, Ks, antialiased=True)
    radii, *_, comp = torch_impl._fully_fused_projection(scene.means, covars, viewmats, Ks, W, H, 0.3,
                                                         calc_compensations=True)
    visible = (ours.radii > 0).all(-1)
    assert visible.sum() > 50
    torch.testing.assert_close(ours.opacities[visible], (scene.opacities[None] * comp)[visible], rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("z_m", [-1.0, 0.0, 0.005])
def test_behind_camera_or_before_near_plane_is_culled(z_m):
    scene = random_scene(1)
    scene.means[:] = torch.tensor([0.0, 0.0, z_m])
    ours, _ = _project(scene, viewmat()[None], pinhole_Ks(1, W, H, 80.0))
    assert (ours.radii == 0).all()
    assert torch.isfinite(ours.means2d).all() and torch.isfinite(ours.conics).all()


def test_isotropic_footprint_in_closed_form():
    """sigma_px^2 = (f sigma / z)^2 + eps2d for an isotropic Gaussian on the optical axis."""
    scene = random_scene(1)
    scene.means[:] = torch.tensor([0.0, 0.0, 2.5])
    scene.scales[:] = 0.04
    ours, _ = _project(scene, viewmat()[None], pinhole_Ks(1, W, H, 80.0))
    var = (80.0 * 0.04 / 2.5) ** 2 + 0.3
    torch.testing.assert_close(ours.conics[0, 0], torch.tensor([1 / var, 0.0, 1 / var]), rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(ours.means2d[0, 0], torch.tensor([W / 2, H / 2]))
    extend = min(3.33, math.sqrt(2 * math.log(255 * scene.opacities[0].item())))
    assert ours.radii[0, 0].tolist() == [math.ceil(extend * math.sqrt(var))] * 2
