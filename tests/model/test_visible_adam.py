"""Visible-only Adam (``optim.visible_adam``): with every row in view it is torch's Adam; rows out of
view keep their values and moments to the bit; rows in view follow Adam on the optimiser's step
count (a closed form); the update is the same at any thread count; surgery carries its moments."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest
import torch

from lhgs.config import ConfigError
from lhgs.model import surgery
from lhgs.model.gaussians import GaussianModel, OptimConfig
from lhgs.model.visible_adam import _PIECE_ROWS, RowRuns, VisibleAdam
from lhgs.train.config import load_train_config, resolved
from tests.model.test_model_surgery import model_after_one_step

SHAPES = [(1000, 3), (300, 15, 3), (7,), (2 * _PIECE_ROWS + 5, 4)]


def _pair(shape, lr=1e-2):
    start = torch.randn(*shape, generator=torch.Generator().manual_seed(0))
    ours, ref = torch.nn.Parameter(start.clone()), torch.nn.Parameter(start.clone())
    return ours, VisibleAdam([{"params": [ours], "lr": lr}], eps=1e-15), ref, torch.optim.Adam(
        [{"params": [ref], "lr": lr}], eps=1e-15, fused=True)


def _grads(shape, steps, seed=1):
    g = torch.Generator().manual_seed(seed)
    # gradients over eight decades, as positions and SH bands see them
    return [torch.randn(*shape, generator=g) * 10.0 ** torch.randint(-6, 2, (1,), generator=g).item()
            for _ in range(steps)]


@pytest.mark.parametrize("shape", SHAPES)
def test_with_every_row_in_view_it_is_torch_adam(shape):
    ours, opt, ref, ref_opt = _pair(shape)
    for grad in _grads(shape, 30):
        ours.grad, ref.grad = grad.clone(), grad.clone()
        opt.step(RowRuns.of(torch.ones(shape[0], dtype=torch.bool), shape[0]))
        ref_opt.step()
    # torch's first moment takes a fused multiply-add where the CPU has one: ulps apart
    torch.testing.assert_close(ours.detach(), ref.detach(), rtol=1e-6, atol=1e-6)
    for key in ("exp_avg", "exp_avg_sq"):  # a moment near 0 by cancellation: ulps of the largest terms
        expected = ref_opt.state[ref][key]
        torch.testing.assert_close(opt.state[ours][key], expected, rtol=1e-5, atol=1e-6 * expected.abs().max().item())
    assert float(opt.state[ours]["step"]) == float(ref_opt.state[ref]["step"]) == 30


@pytest.mark.parametrize("shape", SHAPES)
def test_rows_out_of_view_stay_and_rows_in_view_update_as_alone(shape):
    """A masked update changes nothing outside the mask and, on the rows inside it, gives the
    bits of the same update run on those rows alone."""
    n = shape[0]
    visible = torch.rand(n, generator=torch.Generator().manual_seed(2)) < 0.3
    ours, opt, _, _ = _pair(shape)
    alone = torch.nn.Parameter(ours.detach()[visible].clone())
    alone_opt = VisibleAdam([{"params": [alone], "lr": 1e-2}], eps=1e-15)
    start = ours.detach().clone()
    rows = RowRuns.of(visible, n)
    for grad in _grads(shape, 12):
        ours.grad, alone.grad = grad.clone(), grad[visible].clone()
        opt.step(rows)
        alone_opt.step()
    assert torch.equal(ours.detach()[~visible], start[~visible])
    assert torch.equal(ours.detach()[visible], alone.detach())
    for key in ("exp_avg", "exp_avg_sq"):
        assert not opt.state[ours][key][~visible].any()
        assert torch.equal(opt.state[ours][key][visible], alone_opt.state[alone][key])


def test_a_row_back_in_view_resumes_on_the_optimisers_step_count():
    """Closed form in float64: seen at steps 1 and 3, unseen at step 2 (moments and value held),
    bias-corrected with t = 3 at its second update."""
    lr, b1, b2, eps, g1, g3 = 0.1, 0.9, 0.999, 1e-15, 0.5, -2.0
    p = torch.nn.Parameter(torch.tensor([[1.0], [1.0]]))
    opt = VisibleAdam([{"params": [p], "lr": lr}], eps=eps)
    for grad, seen in ((g1, True), (7.0, False), (g3, True)):
        p.grad = torch.tensor([[grad], [grad]])
        opt.step(RowRuns.of(torch.tensor([seen, True]), 2))
    m1, v1 = (1 - b1) * g1, (1 - b2) * g1 ** 2
    after1 = 1.0 - lr / (1 - b1) * m1 / (np.sqrt(v1) / np.sqrt(1 - b2) + eps)
    m3, v3 = b1 * m1 + (1 - b1) * g3, b2 * v1 + (1 - b2) * g3 ** 2
    expected = after1 - lr / (1 - b1 ** 3) * m3 / (np.sqrt(v3) / np.sqrt(1 - b2 ** 3) + eps)
    assert p.detach()[0, 0].item() == pytest.approx(expected, rel=1e-6)
    assert opt.state[p]["exp_avg"][0, 0].item() == pytest.approx(m3, rel=1e-6)


def test_the_same_bits_at_any_thread_count():
    results = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        ours, opt, _, _ = _pair((5000, 15, 3))
        visible = torch.rand(5000, generator=torch.Generator().manual_seed(3)) < 0.5
        previous = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            for grad in _grads((5000, 15, 3), 5):
                ours.grad = grad
                opt.step(RowRuns.of(visible, 5000))
        finally:
            numba.set_num_threads(previous)
        results.append(ours.detach().clone())
    assert torch.equal(results[0], results[1])


@pytest.mark.parametrize("visible", [[], [True] * 9, [False, True, True, False, True, True, True, False, True]])
def test_row_runs_cover_exactly_the_set_rows(visible):
    mask = torch.tensor(visible, dtype=torch.bool)
    runs = RowRuns.of(mask, len(mask))
    covered = [r for lo, hi in zip(runs.starts, runs.ends) for r in range(lo, hi)]
    assert covered == mask.nonzero().squeeze(1).tolist()


def test_long_runs_are_cut_for_the_threads():
    runs = RowRuns.of(None, 3 * _PIECE_ROWS + 1)
    assert (runs.ends - runs.starts).tolist() == [_PIECE_ROWS] * 3 + [1]


def _visible_model(terms: bool = False) -> GaussianModel:
    model = model_after_one_step()
    return GaussianModel(model.params, OptimConfig(visible_adam=True, visible_adam_terms=terms), scene_scale=1.0,
                         sh_degree=model.sh_degree)


def test_the_model_steps_only_the_gaussians_in_view_and_surgery_keeps_their_moments():
    model = _visible_model()
    assert all(isinstance(opt, VisibleAdam) for opt in model.optimizers.values())
    for p in model.params.values():
        p.grad = torch.ones_like(p)
    model.step(torch.tensor([True, False, True, False, False]))
    before = {k: p.detach().clone() for k, p in model.params.items()}
    moments = {k: model.optimizers[k].state[p]["exp_avg"].clone() for k, p in model.params.items()}
    surgery.duplicate(model, torch.tensor([True, True, False, False, False]), {})
    for name, p in model.params.items():
        state = model.optimizers[name].state[p]
        assert torch.equal(state["exp_avg"], torch.cat([moments[name], moments[name][:2]]))
        p.grad = torch.ones_like(p)
    seen = torch.tensor([False, False, False, True, True, True, False])
    model.step(seen)
    for name, p in model.params.items():
        old = torch.cat([before[name], before[name][:2]])
        assert torch.equal(p.detach()[~seen], old[~seen])
        assert not torch.equal(p.detach()[seen], old[seen])


def test_with_terms_the_parameters_a_term_reaches_advance_on_every_row():
    """visible_adam_terms: a parameter some term gives a gradient out of view (flatness: scales)
    moves on every row; the others stay on the rows in view."""
    model = _visible_model(terms=True)
    before = {k: p.detach().clone() for k, p in model.params.items()}
    for p in model.params.values():
        p.grad = torch.ones_like(p)
    seen = torch.tensor([True, False, False, True, False])
    model.step(seen, frozenset({"scales"}))
    assert not torch.equal(model.params["scales"].detach()[~seen], before["scales"][~seen])
    for name in ("means", "opacities", "shN"):
        assert torch.equal(model.params[name].detach()[~seen], before[name][~seen])
        assert not torch.equal(model.params[name].detach()[seen], before[name][seen])


def test_the_option_is_checked_against_the_model_and_leaves_ids_alone():
    plain = load_train_config("3dgs", "smoke")
    assert "visible_adam" not in resolved(plain, identity=True)["optim"]
    assert resolved(plain)["optim"]["visible_adam"] is False
    on = load_train_config("3dgs", "smoke", ["optim.visible_adam=true"])
    assert resolved(on, identity=True)["optim"]["visible_adam"] is True
    with pytest.raises(ConfigError, match="optim.visible_adam"):
        load_train_config("scaffold_gs", "smoke", ["optim.visible_adam=true"])
    with pytest.raises(ConfigError, match="visible_adam_terms"):
        load_train_config("3dgs", "smoke", ["optim.visible_adam_terms=true"])
    assert "visible_adam_terms" not in resolved(on, identity=True)["optim"]


def test_the_gpu_form_is_the_cpu_pass_in_torch_ops():
    """The torch form a GPU takes, run on the CPU, against the compiled pass (ulps: torch's ops
    may contract to fused multiply-adds)."""
    from lhgs.model.visible_adam import _adam_masked, _scalars

    shape, visible = (400, 4), torch.rand(400, generator=torch.Generator().manual_seed(4)) < 0.4
    ours, opt, _, _ = _pair(shape)
    state = {k: torch.zeros(shape) for k in ("exp_avg", "exp_avg_sq")}
    other = ours.detach().clone()
    for step, grad in enumerate(_grads(shape, 10), start=1):
        ours.grad = grad
        opt.step(RowRuns.of(visible, 400))
        _adam_masked(other.view(-1), grad.view(-1), state["exp_avg"].view(-1), state["exp_avg_sq"].view(-1), 4,
                     visible, _scalars(opt.param_groups[0], {"step": step}))
    torch.testing.assert_close(other, ours.detach(), rtol=1e-6, atol=1e-6)
    assert torch.equal(other[~visible], ours.detach()[~visible])


# In a fresh interpreter: build a model with visible-only Adam (which compiles before the clock),
# then step it as the loop does; print the passes' numbers of compiled signatures after each.
_PROBE = textwrap.dedent("""
    import json
    from lhgs import numerics  # before torch, as every entry point
    import torch
    numerics.apply_runtime()
    from lhgs.init.gaussians import GaussianParams
    from lhgs.model import visible_adam
    from lhgs.model.gaussians import GaussianModel, OptimConfig
    g = torch.Generator().manual_seed(0)
    n = 300
    start = GaussianParams(means=torch.randn(n, 3, generator=g), quats=torch.randn(n, 4, generator=g),
                           scales=torch.full((n, 3), 0.1), opacities=torch.full((n,), 0.5),
                           sh0=torch.randn(n, 1, 3, generator=g), shN=torch.randn(n, 15, 3, generator=g))
    model = GaussianModel.from_params(start, OptimConfig(visible_adam=True), scene_scale=1.0)
    kernels = {"tasks": visible_adam._adam_tasks, "runs": visible_adam._runs}
    warmed = {k: len(d.signatures) for k, d in kernels.items()}
    for _ in range(2):
        for p in model.params.values():
            p.grad = torch.randn(p.shape, generator=g)
        model.step(torch.rand(n, generator=g) < 0.3)
    after = {k: len(d.signatures) for k, d in kernels.items()}
    print(json.dumps({"warmed": warmed, "after": after}))
""")


def test_the_model_compiles_its_pass_before_the_clock_and_a_step_compiles_nothing():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert found["warmed"] == {"tasks": 1, "runs": 1}
    assert found["after"] == found["warmed"], "a step compiled a specialisation the warm-up did not"
