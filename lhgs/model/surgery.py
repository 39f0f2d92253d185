"""Parameter surgery: the one place where the set of Gaussians (or Scaffold-GS's anchors) changes.

Every operation rebuilds each raw parameter as a new leaf and applies the same change to its
Adam moments, so that a cloned Gaussian inherits its parent's moments, a split one starts from
zero moments and a removed one leaves nothing behind. Per-Gaussian strategy statistics (any
tensor in ``state`` whose first dimension is N) follow the same change.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from lhgs.model.base import Model
from lhgs.model.gaussians import GaussianModel
from lhgs.render.camera.covariance import quat_to_rotmat

ParamFn = Callable[[str, Tensor], Tensor]  # (name, raw [N, ...]) -> new raw [M, ...]
StateFn = Callable[[str, Tensor], Tensor]  # (moment name, moment [N, ...]) -> [M, ...]


def update_params(model: Model, param_fn: ParamFn, state_fn: StateFn, names: tuple[str, ...] | None = None) -> None:
    """Replace each named raw parameter by ``param_fn`` of it and each Adam moment by ``state_fn``
    (a row tensor without an optimizer, such as Scaffold-GS's fixed anchors, stays a plain tensor)."""
    for name in names or tuple(model.params):
        old = model.params[name]
        if name not in model.optimizers:
            model.params[name] = param_fn(name, old.detach()).contiguous()
            continue
        new = torch.nn.Parameter(param_fn(name, old.detach()).contiguous())
        opt = model.optimizers[name]
        moments = opt.state.pop(old, {})
        for key, value in moments.items():
            if key != "step":
                moments[key] = state_fn(key, value).contiguous()
        opt.param_groups[0]["params"] = [new]
        if moments:
            opt.state[new] = moments
        model.params[name] = new


def rows(model: Model) -> int:
    """The number of rows of the model's parameters (Gaussians, or Scaffold-GS's anchors)."""
    return int(next(iter(model.params.values())).shape[0])


def _update_state(state: dict, n: int, fn: Callable[[Tensor], Tensor]) -> None:
    for key, value in state.items():
        if isinstance(value, Tensor) and value.dim() > 0 and value.shape[0] == n:
            state[key] = fn(value)


def duplicate(model: GaussianModel, mask: Tensor, state: dict) -> None:
    """Append a copy of every Gaussian in ``mask`` [N] bool, Adam moments included (3DGS clone)."""
    idx = mask.nonzero().squeeze(1)
    n = len(model)
    update_params(model, lambda _, p: torch.cat([p, p[idx]]), lambda _, s: torch.cat([s, s[idx]]))
    _update_state(state, n, lambda v: torch.cat([v, v[idx]]))


def split(model: GaussianModel, mask: Tensor, state: dict, generator: torch.Generator, n_children: int = 2,
          shrink: float = 1.6, revised_opacity: bool = False) -> None:
    """Replace every Gaussian in ``mask`` [N] by ``n_children`` drawn from it, scales divided by
    ``shrink`` (3DGS: 2 children, 1.6). The children's Adam moments start at zero.

    ``revised_opacity`` keeps the pair's combined opacity, 1 - (1 - a)^(1/n) (Rota Bulo et al.),
    as gsplat's option; 3DGS copies the parent's opacity.
    """
    sel = mask.nonzero().squeeze(1)
    rest = (~mask).nonzero().squeeze(1)
    n = len(model)
    scales = torch.exp(model.params["scales"].detach()[sel])  # [S, 3]
    rotmats = quat_to_rotmat(model.params["quats"].detach()[sel])  # [S, 3, 3]
    # Drawn on the generator's device (a CPU generator may serve a CUDA model), then moved.
    noise = torch.randn((n_children, len(sel), 3), generator=generator, device=generator.device,
                        dtype=scales.dtype).to(scales.device)
    offsets = torch.einsum("sij,csj->csi", rotmats, scales[None] * noise)  # [n_children, S, 3]

    def children(name: str, p: Tensor) -> Tensor:
        if name == "means":
            new = (p[sel][None] + offsets).reshape(-1, 3)
        elif name == "scales":
            new = torch.log(scales / shrink).repeat(n_children, 1)
        elif name == "opacities" and revised_opacity:
            alpha = torch.sigmoid(p[sel])
            new = torch.logit(1.0 - (1.0 - alpha) ** (1.0 / n_children)).repeat(n_children)
        else:
            new = p[sel].repeat((n_children,) + (1,) * (p.dim() - 1))
        return torch.cat([p[rest], new])

    def zeros(_: str, s: Tensor) -> Tensor:
        return torch.cat([s[rest], s.new_zeros((n_children * len(sel),) + s.shape[1:])])

    update_params(model, children, zeros)
    _update_state(state, n, lambda v: torch.cat([v[rest], v[sel].repeat((n_children,) + (1,) * (v.dim() - 1))]))


def append(model: Model, new: dict[str, Tensor], state: dict) -> None:
    """Append rows ``new`` (one tensor [M, ...] per parameter name) with zero Adam moments; per-row
    statistics in ``state`` get zero rows (Scaffold-GS's grown anchors)."""
    n, m = rows(model), int(next(iter(new.values())).shape[0])
    update_params(model, lambda name, p: torch.cat([p, new[name].to(p)]),
                  lambda _, s: torch.cat([s, s.new_zeros((m,) + s.shape[1:])]))
    _update_state(state, n, lambda v: torch.cat([v, v.new_zeros((m,) + v.shape[1:])]))


def remove(model: Model, mask: Tensor, state: dict) -> None:
    """Drop every row (Gaussian or anchor) in ``mask`` [N] bool, with its moments and statistics."""
    keep = (~mask).nonzero().squeeze(1)
    n = rows(model)
    update_params(model, lambda _, p: p[keep], lambda _, s: s[keep])
    _update_state(state, n, lambda v: v[keep])


def reset_opacity(model: GaussianModel, value: float) -> None:
    """Clamp every opacity to at most ``value`` (3DGS's reset) and zero the opacity moments."""
    cap = math.log(value / (1.0 - value))
    update_params(model, lambda _, p: torch.clamp(p, max=cap), lambda _, s: torch.zeros_like(s), names=("opacities",))
