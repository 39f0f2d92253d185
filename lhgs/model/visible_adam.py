"""Adam that advances only the Gaussians a step's views saw (``optim.visible_adam``).

Plain Adam updates every row each step: a Gaussian out of view has a zero gradient, yet its
moments decay and its parameters keep moving on their old momentum. gsplat's ``visible_adam``
(``SelectiveAdam``) and Taming 3DGS's sparse Adam leave such rows alone, moments included, and
write only the rows in view: at 50k Gaussians a lighthouse view sees a fraction of the room, so
the update touches a fraction of the memory. It changes results, so it is an option with its own
study (``ablations/visible_adam.toml``), never the default.

One difference from gsplat's kernel is chosen (docs/decisions.md, "Visible-only Adam"): the
bias correction is kept, on the optimiser's step count as in torch's Adam, so that with every
row in view the update is torch's Adam (to float32 rounding), and the option changes one thing.

The update is one parallel pass over the visible rows in place; each element's arithmetic
depends on nothing else, so the result is the same at any thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import torch
from torch import Tensor

_PIECE_ROWS = 2048  # rows a task takes at most, so that the threads share a long run of rows


@dataclass(frozen=True)
class RowRuns:
    """The rows to update, formed once a step and shared by every parameter's update: ``mask`` [N]
    bool (None: every row) and, for a mask on the CPU, its runs [starts[k], ends[k]) of
    consecutive rows (int64 [R] each), none longer than ``_PIECE_ROWS``."""

    mask: Tensor | None
    starts: np.ndarray | None
    ends: np.ndarray | None

    @classmethod
    def of(cls, visible: Tensor | None, n: int) -> RowRuns:
        """The rows set in ``visible`` [n] bool (every row where it is None)."""
        if visible is not None and visible.device.type != "cpu":
            return cls(visible, None, None)  # the device's update takes the mask itself
        bounds = _runs(np.ones(n, dtype=np.bool_) if visible is None else visible.numpy(), _PIECE_ROWS)
        return cls(visible, bounds[:, 0], bounds[:, 1])


@numba.njit(cache=True)
def _runs(mask, longest):
    """[R, 2] int64: (start, end) of each run of set entries of ``mask`` [n] bool, cut to at most
    ``longest`` entries a run (one serial pass: the runs are a few hundred a view)."""
    out = np.empty((mask.shape[0] // 2 + 1 + mask.shape[0] // longest, 2), dtype=np.int64)
    count, i, n = 0, 0, mask.shape[0]
    while i < n:
        if not mask[i]:
            i += 1
            continue
        start = i
        while i < n and mask[i] and i - start < longest:
            i += 1
        out[count, 0], out[count, 1] = start, i
        count += 1
    return out[:count]


@numba.njit(cache=True, parallel=True)
def _adam_tasks(params, grads, exp_avgs, exp_avg_sqs, tasks, scalars):
    """Adam in place on the elements [lo, hi) of array ``a`` for each task (a, lo, hi) of ``tasks``
    [T, 3] int64, over tuples of flat float32 arrays (one per tensor); ``scalars`` [A, 6] float32
    holds each array's step size, 1 - beta1, beta2, 1 - beta2, eps and sqrt of bias correction 2.

    The operations are torch's CPU kernel's, in its order, but with no fused multiply-add: torch's
    moments take one where the CPU has it, so the two differ by an ulp or so, while this pass
    gives the same bits on every CPU. Each task is one loop over views that start at it, so every
    index is non-negative (numba wraps negative indices, a branch per load that keeps a loop
    scalar) and the compiler vectorises it."""
    for t in numba.prange(tasks.shape[0]):
        a, lo, hi = tasks[t, 0], tasks[t, 1], tasks[t, 2]
        step_size, coef1, beta2, coef2, eps, bias_correction2_sqrt = (
            scalars[a, 0], scalars[a, 1], scalars[a, 2], scalars[a, 3], scalars[a, 4], scalars[a, 5])
        p, g, m, v = params[a][lo:hi], grads[a][lo:hi], exp_avgs[a][lo:hi], exp_avg_sqs[a][lo:hi]
        for i in range(hi - lo):
            m[i] = m[i] + coef1 * (g[i] - m[i])
            v[i] = v[i] * beta2 + coef2 * g[i] * g[i]
            p[i] = p[i] - step_size * m[i] / (np.sqrt(v[i]) / bias_correction2_sqrt + eps)


class VisibleAdam(torch.optim.Optimizer):
    """Adam over single-tensor groups of rows ([N, ...] float32) whose ``step(rows)`` updates only
    the rows ``rows`` (every row where it is None).

    The state keeps torch's Adam layout (``step``, ``exp_avg``, ``exp_avg_sq``), so parameter
    surgery (``lhgs.model.surgery``) handles both optimisers alike."""

    def __init__(self, params: list[dict], eps: float, betas: tuple[float, float] = (0.9, 0.999)):
        super().__init__(params, {"lr": 1e-3, "betas": betas, "eps": eps})

    def step(self, rows: RowRuns | None = None) -> None:  # type: ignore[override]
        step_visible([self], [rows])

    def advance(self) -> list[tuple[dict, dict]]:
        """Count one step on every group with a gradient; returns those (group, state) pairs."""
        out = []
        for group in self.param_groups:
            (param,) = group["params"]
            if param.grad is None:
                continue
            state = self.state[param]
            if not state:
                state.update(step=torch.tensor(0.0), exp_avg=torch.zeros_like(param),
                             exp_avg_sq=torch.zeros_like(param))
            state["step"] += 1
            out.append((group, state))
        return out


@torch.no_grad()
def step_visible(optimizers: list[VisibleAdam], rows: list[RowRuns | None]) -> None:
    """One step of each optimiser of ``optimizers`` on its rows ``rows[i]`` (every row where None):
    one compiled pass for all their tensors on the CPU (a model's six parameters share a launch)."""
    arrays, scalars, runs = [], [], []
    for group, state, own in ((g, s, r) for opt, r in zip(optimizers, rows, strict=True) for g, s in opt.advance()):
        param = group["params"][0]
        # view(-1) refuses a tensor it would have to copy: the update is written in place
        tensors = (param.detach().view(-1), param.grad.contiguous().view(-1), state["exp_avg"].view(-1),
                   state["exp_avg_sq"].view(-1))
        width = param[0].numel() if len(param) else 0
        if param.device.type != "cpu":
            if param.numel():
                _adam_masked(*tensors, width, None if own is None else own.mask, _scalars(group, state))
            continue
        arrays.append(tuple(t.numpy() for t in tensors))
        scalars.append(_scalars(group, state))
        runs.append((own or RowRuns.of(None, len(param)), width))
    if arrays:
        _adam_tasks(*zip(*arrays), _tasks(runs), np.array(scalars, dtype=np.float32))


def _tasks(runs_and_widths: list[tuple[RowRuns, int]]) -> np.ndarray:
    """[T, 3] int64: (array, first element, end element) of every run of rows of array ``a``, whose
    rows are ``width`` elements, for each (runs, width) in ``runs_and_widths``."""
    return np.concatenate([np.stack([np.full_like(runs.starts, a), runs.starts * w, runs.ends * w], axis=1)
                           for a, (runs, w) in enumerate(runs_and_widths) if w]
                          or [np.zeros((0, 3), dtype=np.int64)])


def _adam_masked(param: Tensor, grad: Tensor, exp_avg: Tensor, exp_avg_sq: Tensor, width: int,
                 mask: Tensor | None, scalars: tuple[float, ...]) -> None:
    """The same update in torch ops, in place, for flat tensors of rows of ``width`` elements on a
    GPU: the rows ``mask`` [N] bool (every row where None) are gathered, updated and written back."""
    step_size, coef1, beta2, coef2, eps, bias_correction2_sqrt = (float(np.float32(x)) for x in scalars)
    param, grad, exp_avg, exp_avg_sq = (t.view(-1, width) for t in (param, grad, exp_avg, exp_avg_sq))
    rows = slice(None) if mask is None else mask.nonzero().squeeze(1)
    g, m, v = grad[rows], exp_avg[rows], exp_avg_sq[rows]
    m = m + coef1 * (g - m)
    v = v * beta2 + coef2 * g * g
    exp_avg[rows], exp_avg_sq[rows] = m, v
    param[rows] = param[rows] - step_size * m / (torch.sqrt(v) / bias_correction2_sqrt + eps)


def _scalars(group: dict, state: dict) -> tuple[float, ...]:
    """The kernel's scalars in float64 (rounded once to float32 where used), as torch's Adam forms
    them: step size, 1 - beta1, beta2, 1 - beta2, eps, sqrt of bias correction 2."""
    step = float(state["step"])
    beta1, beta2 = group["betas"]
    step_size = group["lr"] / (1.0 - beta1 ** step)
    return step_size, 1.0 - beta1, beta2, 1.0 - beta2, group["eps"], math.sqrt(1.0 - beta2 ** step)


def compile_visible_adam(n_tensors: int) -> None:
    """Compile (or load from numba's cache) the update of ``n_tensors`` tensors at once (the pass is
    typed by its number of arrays) before a run's clock starts."""
    optimizers = []
    for _ in range(n_tensors):
        p = torch.zeros(2, 3, requires_grad=True)
        p.grad = torch.ones(2, 3)
        optimizers.append(VisibleAdam([{"params": [p], "lr": 1e-3}], eps=1e-15))
    step_visible(optimizers, [RowRuns.of(torch.tensor([True, False]), 2)] * n_tensors)
