"""L_smooth: forward-difference total variation of the rendered normals, per direction."""

from __future__ import annotations

import pytest
import torch

from lhgs.context.render import Render
from lhgs.context.step import StepContext
from lhgs.regularizer.normal_smooth import NormalSmooth

H, W = 10, 14


def _ctx(normals, alphas=None):
    alphas = torch.ones_like(normals[..., :1]) if alphas is None else alphas
    render = Render(image=None, raw_image=None, alphas=alphas, depth=None, normals=normals, meta={})
    return StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(normals.shape[0]), cameras=None,
                       train_cameras=None, target=None, render=render)


def _grid(C=1):
    rows = torch.arange(H, dtype=torch.float32)[:, None].expand(H, W)
    cols = torch.arange(W, dtype=torch.float32)[None, :].expand(H, W)
    return rows.expand(C, H, W), cols.expand(C, H, W)


def test_constant_normals_give_zero():
    normals = torch.tensor([0.6, 0.0, -0.8]).expand(2, H, W, 3).clone()
    assert NormalSmooth().loss(_ctx(normals)).item() == 0.0


def test_ramp_gives_its_slopes():
    # x channel rises by a per column and z falls by a, y channel rises by b per row:
    # every x pair differs by 2a (summed over channels), every y pair by b.
    a, b = 0.03, 0.05
    rows, cols = _grid(C=2)
    normals = torch.stack([a * cols, b * rows, -1.0 - a * cols], dim=-1).requires_grad_(True)
    loss = NormalSmooth().loss(_ctx(normals))
    assert loss.item() == pytest.approx(2 * a + b, abs=1e-6)
    loss.backward()
    assert torch.isfinite(normals.grad).all()


def test_silhouette_against_empty_pixels_is_ignored():
    normals = torch.tensor([0.0, 0.0, -1.0]).expand(1, H, W, 3).clone()
    alphas = torch.ones(1, H, W, 1)
    normals[:, :, W // 2 :] = 0.0  # the renderer writes 0 where nothing was rendered
    alphas[:, :, W // 2 :] = 0.0
    assert NormalSmooth().loss(_ctx(normals, alphas)).item() == 0.0


def test_step_edge_is_averaged_over_pairs_per_direction():
    # A vertical edge between two normals: one x pair per row crosses it, no y pair does.
    normals = torch.tensor([0.0, 0.0, -1.0]).expand(1, H, W, 3).clone()
    normals[:, :, W // 2 :] = torch.tensor([0.6, 0.0, -0.8])
    expected = (0.6 + 0.2) * H / (H * (W - 1))
    assert NormalSmooth().loss(_ctx(normals)).item() == pytest.approx(expected, abs=1e-6)


def test_single_column_and_empty_render_are_finite():
    rows = torch.arange(H, dtype=torch.float32)[None, :, None, None]
    column = (0.1 * rows).expand(1, H, 1, 3).clone()
    assert NormalSmooth().loss(_ctx(column)).item() == pytest.approx(0.3, abs=1e-6)  # y terms only
    empty = torch.zeros(1, H, W, 3, requires_grad=True)
    loss = NormalSmooth().loss(_ctx(empty, torch.zeros(1, H, W, 1)))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(empty.grad).all()
