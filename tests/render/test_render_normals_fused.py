"""The compiled camera-normal kernel against the torch reference ``normals.camera_normals`` on
``quat_to_rotmat``: values and the gradients of the quaternions and the cameras' rotations, for
one and three cameras, non-unit quaternions, each smallest axis, and Gaussians on both sides of
the cameras (so both signs of the facing flip occur)."""

from __future__ import annotations

import pytest
import torch

from lhgs.render.camera.covariance import quat_to_rotmat
from lhgs.render.colour.normals import camera_normals
from lhgs.render.colour.normals_fused import camera_normals_fused

N = 400


def gaussians(seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    quats = 2.0 * torch.randn(N, 4, generator=g)  # far from unit length
    scales = torch.rand(N, 3, generator=g) + 0.01
    scales[:10] = 0.5  # ties: the first axis wins, in both forms
    means = torch.randn(N, 3, generator=g)
    return quats, scales, means


def viewmats(C: int) -> torch.Tensor:
    """[C, 4, 4] world-to-camera matrices of cameras inside the cloud, looking different ways."""
    g = torch.Generator().manual_seed(7)
    Q, _ = torch.linalg.qr(torch.randn(C, 3, 3, generator=g))
    Q = Q * torch.sign(torch.linalg.det(Q))[:, None, None]
    out = torch.eye(4).repeat(C, 1, 1)
    out[:, :3, :3] = Q
    out[:, :3, 3] = 0.2 * torch.randn(C, 3, generator=g)
    return out


def normals_and_grads(fn, quats, scales, means, views, weights):
    q, v = quats.clone().requires_grad_(True), views.clone().requires_grad_(True)
    out = fn(q, scales, means, v)
    (out * weights).sum().backward()
    return out.detach(), q.grad, v.grad


@pytest.mark.parametrize("C", [1, 3])
def test_matches_torch_reference(C):
    quats, scales, means = gaussians(C)
    views = viewmats(C)
    weights = torch.randn(C, N, 3, generator=torch.Generator().manual_seed(1))
    got = normals_and_grads(camera_normals_fused, quats, scales, means, views, weights)
    want = normals_and_grads(lambda q, s, m, v: camera_normals(quat_to_rotmat(q), s, m, v),
                             quats, scales, means, views, weights)
    torch.testing.assert_close(got[0], want[0], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(got[1], want[1], atol=1e-5, rtol=1e-5, msg=lambda m: f"grad of quats: {m}")
    torch.testing.assert_close(got[2], want[2], atol=1e-4, rtol=1e-5, msg=lambda m: f"grad of viewmats: {m}")
    # Non-trivial cases: both flip signs occur, and the gradients are not zero.
    world = torch.einsum("cji,cnj->cni", views[:, :3, :3], got[0])  # back to the world frame
    axis = quat_to_rotmat(quats).gather(2, scales.argmin(-1)[:, None, None].expand(-1, 3, 1))[..., 0]
    signs = (world * axis).sum(-1)
    assert (signs > 0.99).any() and (signs < -0.99).any()
    assert got[1].abs().max() > 1e-2 and got[2][:, :3, :3].abs().max() > 1e-2


def test_outputs_are_unit_and_face_the_camera():
    quats, scales, means = gaussians()
    views = viewmats(2)
    out = camera_normals_fused(quats, scales, means, views)
    torch.testing.assert_close(out.norm(dim=-1), torch.ones(2, N), atol=1e-6, rtol=0)
    means_c = torch.einsum("cij,nj->cni", views[:, :3, :3], means) + views[:, None, :3, 3]
    assert torch.all((out * means_c).sum(-1) <= 1e-6)  # the normal points back towards the centre
