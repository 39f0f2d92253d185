"""The fused pixel terms (normal_cos, normal_smooth, depth_normal) against their torch forms."""

from __future__ import annotations

import dataclasses

import numba
import pytest
import torch

from lhgs.context.cameras import Cameras
from lhgs.context.render import Render
from lhgs.context.step import Priors, StepContext
from lhgs.regularizer.depth_normal import DepthNormal
from lhgs.regularizer.normal_cos import NormalCos
from lhgs.regularizer.normal_smooth import NormalSmooth

H, W = 30, 41


def _maps(seed, C=2, coverage=0.7, holes=0.2):
    """Random render and prior maps: unit normals, depths 1-4 m, alphas with ~``coverage`` above 0.5,
    a prior with ~``holes`` of its pixels missing (all zero)."""
    g = torch.Generator().manual_seed(seed)
    unit = lambda: torch.nn.functional.normalize(torch.randn(C, H, W, 3, generator=g), dim=-1)  # noqa: E731
    prior = unit() * (torch.rand(C, H, W, 1, generator=g) > holes)
    alphas = torch.where(torch.rand(C, H, W, 1, generator=g) < coverage, 0.9, 0.2)
    depth = 1.0 + 3.0 * torch.rand(C, H, W, 1, generator=g)
    Ks = torch.tensor([[40.0, 0.0, 19.0], [0.0, 36.0, 14.0], [0.0, 0.0, 1.0]]).expand(C, 3, 3).clone()
    return unit(), prior, alphas, depth, Ks


def _ctx(normals, prior, alphas, depth, Ks):
    C = normals.shape[0]
    render = Render(image=None, raw_image=None, alphas=alphas, depth=depth, normals=normals, meta={})
    cameras = Cameras(viewmats=torch.eye(4).expand(C, 4, 4), Ks=Ks, width=W, height=H)
    return StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(C), cameras=cameras,
                       train_cameras=None, target=None, render=render, priors=Priors(normal=prior))


TERMS = [NormalCos(), NormalSmooth(), DepthNormal(), DepthNormal(normal_source="rendered")]


def _value_and_grads(term, maps):
    normals, prior, alphas, depth, Ks = (m.clone() for m in maps)
    normals.requires_grad_(True)
    depth.requires_grad_(True)
    value = term.loss(_ctx(normals, prior, alphas, depth, Ks))
    grads = torch.autograd.grad(value, (normals, depth), allow_unused=True, materialize_grads=True)
    return value.detach(), grads


@pytest.mark.parametrize("term", TERMS, ids=lambda t: f"{type(t).__name__}-{getattr(t, 'normal_source', '')}")
@pytest.mark.parametrize("coverage", [0.7, 1.0, 0.0])
def test_fused_equals_the_torch_form(term, coverage):
    maps = _maps(0, coverage=coverage)
    value, grads = _value_and_grads(term, maps)
    fused_value, fused_grads = _value_and_grads(dataclasses.replace(term, fused=True), maps)
    assert fused_value.dtype == value.dtype and fused_value.shape == ()
    assert abs(fused_value.item() - value.item()) <= 1e-6 * max(1.0, abs(value.item()))
    for ours, ref in zip(fused_grads, grads):
        scale = max(ref.abs().max().item(), 1e-30)
        assert (ours - ref).abs().max().item() <= 1e-5 * scale
    if coverage == 0.0:  # nothing covered: 0, and no gradient (masked_mean's empty case)
        assert fused_value.item() == 0.0 and all(g.abs().max().item() == 0.0 for g in fused_grads)


def test_depth_normal_is_zero_on_a_plane_with_its_normal():
    _, _, alphas, _, Ks = _maps(1, C=1, coverage=1.0)
    rays = torch.stack(torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")[::-1], -1)
    rx, ry = (rays[..., 0] - 19.0) / 40.0, (rays[..., 1] - 14.0) / 36.0
    depth = (2.0 / (1.0 - 0.3 * rx - 0.1 * ry))[None, :, :, None]  # the plane z = 2 + 0.3x + 0.1y
    normal = torch.nn.functional.normalize(torch.tensor([0.3, 0.1, -1.0]), dim=0).expand(1, H, W, 3).clone()
    term = DepthNormal(fused=True)
    assert term.loss(_ctx(normal, normal, alphas, depth, Ks)).item() < 1e-6


def test_same_bits_at_any_thread_count():
    maps = _maps(2)
    before = numba.get_num_threads()
    results = []
    try:
        for threads in (1, before):
            numba.set_num_threads(threads)
            results.append([_value_and_grads(dataclasses.replace(t, fused=True), maps) for t in TERMS])
    finally:
        numba.set_num_threads(before)
    for (v1, g1), (v2, g2) in zip(*results):
        assert torch.equal(v1, v2) and all(torch.equal(a, b) for a, b in zip(g1, g2))


@pytest.mark.parametrize("term", TERMS, ids=lambda t: f"{type(t).__name__}-{getattr(t, 'normal_source', '')}")
def test_float64_maps_take_the_float32_pass_and_get_float64_gradients(term):
    maps = tuple(m.double() for m in _maps(4))
    value, grads = _value_and_grads(term, maps)
    fused_value, fused_grads = _value_and_grads(dataclasses.replace(term, fused=True), maps)
    assert fused_value.dtype == torch.float64 and all(g.dtype == torch.float64 for g in fused_grads)
    assert abs(fused_value.item() - value.item()) <= 1e-6 * max(1.0, abs(value.item()))
