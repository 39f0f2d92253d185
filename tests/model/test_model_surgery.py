"""Parameter surgery: rows, Adam moments and per-Gaussian strategy statistics change together;
split children are drawn from the parent's Gaussian with scales / 1.6."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.init.gaussians import GaussianParams
from lhgs.model import surgery
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.render.camera.covariance import covariance_3d, quat_to_rotmat


def model_after_one_step(n: int = 5, seed: int = 0) -> GaussianModel:
    """A random model whose Adam moments are non-zero (one step on a per-row loss)."""
    g = torch.Generator().manual_seed(seed)
    params = GaussianParams(
        means=torch.randn(n, 3, generator=g), quats=torch.randn(n, 4, generator=g),
        scales=0.05 + 0.1 * torch.rand(n, 3, generator=g), opacities=0.1 + 0.8 * torch.rand(n, generator=g),
        sh0=torch.randn(n, 1, 3, generator=g), shN=torch.randn(n, 3, 3, generator=g),
    )
    model = GaussianModel.from_params(params, OptimConfig(), scene_scale=1.0)
    step(model, seed)
    return model


def step(model: GaussianModel, seed: int, rows: torch.Tensor | None = None) -> None:
    """One Adam step on a sum of per-row terms (rows do not interact); ``rows`` [N0] bool picks
    this model's rows out of noise drawn for a model of N0 rows."""
    g = torch.Generator().manual_seed(100 + seed)
    model.zero_grad()
    loss = torch.zeros(())
    for p in model.params.values():
        noise = torch.randn((len(rows) if rows is not None else p.shape[0],) + p.shape[1:], generator=g)
        loss = loss + (p * (noise if rows is None else noise[rows])).sum() + (p ** 2).sum()
    loss.backward()
    model.step()


def moments(model: GaussianModel, name: str) -> dict[str, torch.Tensor]:
    state = model.optimizers[name].state[model.params[name]]
    return {k: v for k, v in state.items() if k != "step"}


def test_duplicate_appends_copies_with_their_moments_and_statistics():
    model = model_after_one_step()
    before = {k: (p.detach().clone(), {m: v.clone() for m, v in moments(model, k).items()})
              for k, p in model.params.items()}
    mask = torch.tensor([False, True, False, True, False])
    state = {"grad2d": torch.arange(5.0), "other": torch.zeros(2), "scene_scale": 1.0}
    surgery.duplicate(model, mask, state)
    assert len(model) == 7
    for name, (old, old_moments) in before.items():
        torch.testing.assert_close(model.params[name].detach(), torch.cat([old, old[[1, 3]]]))
        for key, value in old_moments.items():
            torch.testing.assert_close(moments(model, name)[key], torch.cat([value, value[[1, 3]]]))
    torch.testing.assert_close(state["grad2d"], torch.tensor([0.0, 1, 2, 3, 4, 1, 3]))
    assert state["other"].shape == (2,)  # not per-Gaussian: untouched


def test_surgery_leaves_the_untouched_rows_on_the_same_adam_trajectory():
    # The kept rows of a model after remove take exactly the next step of an untouched model.
    model, reference = model_after_one_step(seed=1), model_after_one_step(seed=1)
    mask = torch.tensor([True, False, False, True, False])
    surgery.remove(model, mask, {})
    step(reference, 2)
    kept_rows = {k: p.detach()[~mask] for k, p in reference.params.items()}
    step(model, 2, rows=~mask)
    for name, rows in kept_rows.items():
        torch.testing.assert_close(model.params[name].detach(), rows)


def test_remove_drops_rows_moments_and_statistics_together():
    model = model_after_one_step()
    old_means, old_m = model.means.detach().clone(), moments(model, "means")["exp_avg"].clone()
    state = {"count": torch.arange(5.0)}
    mask = torch.tensor([True, False, True, False, False])
    surgery.remove(model, mask, state)
    torch.testing.assert_close(model.means.detach(), old_means[[1, 3, 4]])
    torch.testing.assert_close(moments(model, "means")["exp_avg"], old_m[[1, 3, 4]])
    torch.testing.assert_close(state["count"], torch.tensor([1.0, 3.0, 4.0]))
    surgery.remove(model, torch.ones(3, dtype=torch.bool), state)
    assert len(model) == 0 and state["count"].shape == (0,)


def test_split_children_start_with_zero_moments_and_inherit_statistics():
    model = model_after_one_step()
    old = {k: p.detach().clone() for k, p in model.params.items()}
    old_v = moments(model, "sh0")["exp_avg_sq"].clone()
    state = {"count": torch.arange(5.0)}
    mask = torch.tensor([False, False, True, False, True])
    surgery.split(model, mask, state, torch.Generator().manual_seed(0))
    assert len(model) == 7
    rest = [0, 1, 3]
    torch.testing.assert_close(moments(model, "sh0")["exp_avg_sq"][:3], old_v[rest])
    assert (moments(model, "sh0")["exp_avg_sq"][3:] == 0).all()
    # Children: child 0 of every parent, then child 1 of every parent.
    parents = [2, 4, 2, 4]
    torch.testing.assert_close(model.params["quats"].detach(), torch.cat([old["quats"][rest], old["quats"][parents]]))
    torch.testing.assert_close(model.scales[3:], torch.exp(old["scales"][parents]) / 1.6)
    torch.testing.assert_close(model.params["opacities"].detach()[3:], old["opacities"][parents])
    torch.testing.assert_close(state["count"], torch.tensor([0.0, 1, 3, 2, 4, 2, 4]))


def test_split_children_means_are_drawn_from_the_parent_gaussian():
    model = model_after_one_step(n=1, seed=4)
    mean = model.means.detach()[0].clone()
    cov = covariance_3d(quat_to_rotmat(model.quats.detach()), model.scales.detach())[0]  # [3, 3] metres^2
    n = 20_000
    surgery.split(model, torch.tensor([True]), {}, torch.Generator().manual_seed(5), n_children=n)
    samples = model.means.detach().double()
    # Sample mean within 4 standard errors per axis; covariance within a few per cent.
    se = torch.sqrt(torch.diagonal(cov).double() / n)
    assert ((samples.mean(0) - mean.double()).abs() < 4 * se).all()
    emp = torch.cov(samples.T)
    assert torch.linalg.matrix_norm(emp - cov.double()) / torch.linalg.matrix_norm(cov.double()) < 0.04


def test_split_with_revised_opacity_keeps_the_pair_opacity():
    model = model_after_one_step()
    alpha = model.opacities.detach()[0].item()
    surgery.split(model, torch.tensor([True, False, False, False, False]), {}, torch.Generator(), revised_opacity=True)
    child = model.opacities.detach()[-1].item()
    assert 1 - (1 - child) ** 2 == pytest.approx(alpha, rel=1e-5)


def test_reset_opacity_clamps_and_zeroes_only_the_opacity_moments():
    model = model_after_one_step()
    before = model.opacities.detach().clone()
    means_m = moments(model, "means")["exp_avg"].clone()
    surgery.reset_opacity(model, 0.01)
    torch.testing.assert_close(model.opacities.detach(), torch.clamp(before, max=0.01))
    assert all((v == 0).all() for v in moments(model, "opacities").values())
    torch.testing.assert_close(moments(model, "means")["exp_avg"], means_m)
    assert math.isclose(model.opacities.max().item(), 0.01, rel_tol=1e-5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_split_on_a_cuda_model_accepts_a_cpu_generator():
    model = model_after_one_step()
    model.params = {k: torch.nn.Parameter(p.detach().cuda()) for k, p in model.params.items()}
    for name, opt in model.optimizers.items():
        opt.state.clear()
        opt.param_groups[0]["params"] = [model.params[name]]
    surgery.split(model, torch.ones(5, dtype=torch.bool, device="cuda"), {}, torch.Generator().manual_seed(0))
    assert model.means.device.type == "cuda" and len(model) == 10
