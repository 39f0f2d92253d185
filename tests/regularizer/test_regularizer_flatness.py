"""L_flat: the mean over Gaussians of the smallest world scale."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from lhgs.context.step import StepContext
from lhgs.regularizer.flatness import Flatness


def _ctx(scales):
    model = SimpleNamespace(scales=scales)  # the term reads only the activated scales
    return StepContext(step=0, clock=None, model=model, frame_ids=torch.zeros(1), cameras=None, train_cameras=None,
                       target=None)


def test_mean_of_smallest_scales():
    scales = torch.tensor([[0.3, 0.02, 0.4], [0.001, 0.5, 0.5], [0.2, 0.2, 0.05]], requires_grad=True)
    loss = Flatness().loss(_ctx(scales))
    assert loss.item() == pytest.approx((0.02 + 0.001 + 0.05) / 3, rel=1e-6)
    loss.backward()
    expected_grad = torch.zeros(3, 3)
    expected_grad[0, 1] = expected_grad[1, 0] = expected_grad[2, 2] = 1 / 3  # only the smallest axis is pulled
    torch.testing.assert_close(scales.grad, expected_grad)


def test_through_the_log_parameterisation():
    log_scales = torch.log(torch.tensor([[1.0, 2.0, 4.0], [0.5, 0.25, 8.0]])).requires_grad_(True)
    loss = Flatness().loss(_ctx(torch.exp(log_scales)))
    assert loss.item() == pytest.approx((1.0 + 0.25) / 2)
    loss.backward()
    assert log_scales.grad[0, 0].item() == pytest.approx(0.5) and log_scales.grad[1, 1].item() == pytest.approx(0.125)


def test_no_gaussians_gives_a_differentiable_zero():
    scales = torch.zeros(0, 3, requires_grad=True)
    loss = Flatness().loss(_ctx(scales))
    loss.backward()
    assert loss.item() == 0.0 and loss.requires_grad
