"""Scaffold-GS's anchors and decoder: voxel anchors, the decoded neural Gaussians' shapes and
formulas, the opacity mask, the visible subset, gradient flow to anchor features, offsets,
scalings and the three MLPs, and the volume regularizer in closed form."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lhgs.model.scaffold import ScaffoldConfig, ScaffoldModel, volume_regularizer, voxel_anchors


def test_voxel_anchors_are_the_centres_of_occupied_voxels():
    points = np.array([[0.01, 0.01, 0.01], [0.02, 0.03, 0.04], [0.11, 0.0, 0.0], [0.15, 0.05, 0.09]])
    anchors, size = voxel_anchors(points, 0.1)
    assert size == 0.1
    np.testing.assert_allclose(anchors, [[0.05, 0.05, 0.05], [0.15, 0.05, 0.05]])
    grid = np.stack(np.meshgrid(*[np.arange(4) * 0.02] * 3), -1).reshape(-1, 3)
    _, auto = voxel_anchors(grid, 0.0)  # the median nearest-neighbour distance
    assert auto == pytest.approx(0.02)


def model(n: int = 6, seed: int = 0) -> ScaffoldModel:
    torch.manual_seed(seed)
    anchors = np.random.default_rng(seed).normal(size=(n, 3)) + np.array([0.0, 0.0, 3.0])
    m = ScaffoldModel(anchors, 0.05)
    with torch.no_grad():
        m.offsets.normal_()
        m.features.normal_()
    return m


def test_decoded_gaussians_follow_the_formulas():
    m = model()
    centre = torch.tensor([0.1, -0.2, 0.0])
    g = m.decode(centre)
    k = m.cfg.n_offsets
    M = len(g.means)
    assert 0 < M <= len(m) * k
    for t, shape in ((g.quats, (M, 4)), (g.scales, (M, 3)), (g.opacities, (M,)), (g.colors, (M, 3))):
        assert t.shape == shape
    torch.testing.assert_close(g.quats.norm(dim=1), torch.ones(M))
    assert torch.all(g.opacities > 0) and torch.all((g.colors > 0) & (g.colors < 1))
    scaling = torch.exp(m.log_scaling)  # [A, 6]
    assert torch.all(g.scales < scaling[g.anchor, 3:] + 1e-9)
    want = m.anchors[g.anchor] + m.offsets[g.anchor, g.offset] * scaling[g.anchor, :3]
    torch.testing.assert_close(g.means, want)


def test_only_positive_opacities_are_kept():
    m = model()
    centre = torch.zeros(3)
    view = m.anchors - centre
    dist = view.norm(dim=1, keepdim=True)
    raw = m.mlps["opacity"](torch.cat([m.features, view / dist, dist], 1)).reshape(-1)
    g = m.decode(centre)
    assert len(g.opacities) == int((raw > 0).sum()) and 0 < len(g.opacities) < raw.numel()
    torch.testing.assert_close(g.opacities, raw[raw > 0])
    with torch.no_grad():
        m.mlps["opacity"][2].bias.fill_(-100.0)  # every tanh negative: nothing to render
    assert len(m.decode(centre).means) == 0


def test_visible_subset_decodes_only_those_anchors():
    m = model()
    visible = torch.tensor([True, False, True, False, False, False])
    g = m.decode(torch.zeros(3), visible)
    assert set(g.anchor.tolist()) <= {0, 2}


def test_gradients_reach_features_offsets_scalings_and_every_mlp():
    m = model()
    g = m.decode(torch.tensor([0.3, 0.1, -0.5]))
    loss = g.means.sum() + g.scales.sum() + g.quats[:, 1].sum() + g.opacities.sum() + g.colors.sum()
    loss.backward()
    for name in ("features", "offsets", "log_scaling"):
        assert getattr(m, name).grad.abs().sum() > 0, name
    for mlp in m.mlps.values():
        assert mlp[0].weight.grad.abs().sum() > 0 and mlp[2].weight.grad.abs().sum() > 0
    assert m.anchors.grad is None  # anchor positions do not learn (Scaffold-GS: lr 0)


def test_volume_regularizer_is_the_mean_product_of_scales():
    m = model()
    g = m.decode(torch.zeros(3))
    g.scales = torch.tensor([[0.1, 0.2, 0.3], [1.0, 2.0, 0.5]])
    assert volume_regularizer(g).item() == pytest.approx((0.006 + 1.0) / 2)


def test_config_validation():
    with pytest.raises(ValueError, match="n_offsets"):
        ScaffoldConfig(n_offsets=0).validate()
