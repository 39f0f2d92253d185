"""The renderer's stiff inputs, each rendered forward and backward on the compiled ``cpu`` kernel
and its ``torch`` twin: outputs and gradients must be finite, and the two backends agree."""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.render import rasterize
from lhgs.stability.case import Case, Observation

W, H = 32, 24
AGREE = 1e-3  # relative (to the image's peak) agreement of the two backends on these extremes


def _scene(n: int = 20, seed: int = 7) -> dict[str, Tensor]:
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g) * 2 - 1) * 0.5
    means[:, 2] = 1.0 + 2.0 * torch.rand(n, generator=g)
    return {"means": means, "quats": torch.randn(n, 4, generator=g),
            "scales": 0.02 + 0.28 * torch.rand(n, 3, generator=g),
            "opacities": 0.1 + 0.85 * torch.rand(n, generator=g), "colors": torch.rand(n, 3, generator=g)}


def _K(width: int = W, height: int = H, focal: float = 30.0) -> Tensor:
    return torch.tensor([[[focal, 0.0, width / 2], [0.0, focal, height / 2], [0.0, 0.0, 1.0]]])


def _render(scene: dict[str, Tensor], backend: str, sh_degree: int | None = None, size=(W, H)):
    leaves = {k: v.detach().clone().requires_grad_(True) for k, v in scene.items()}
    image, alphas, meta = rasterize(leaves["means"], leaves["quats"], leaves["scales"], leaves["opacities"],
                                    leaves["colors"], torch.eye(4)[None], _K(*size), size[0], size[1],
                                    sh_degree=sh_degree, render_mode="RGB+ED", backend=backend)
    (image[..., :3].sum() + alphas.sum()).backward()
    grads = [v.grad for v in leaves.values() if v.grad is not None]
    return image.detach(), alphas.detach(), grads


def _compare(scene: dict[str, Tensor], sh_degree: int | None = None, size=(W, H), extra=None) -> Observation:
    out = {}
    for backend in ("cpu", "torch"):
        image, alphas, grads = _render(scene, backend, sh_degree, size)
        finite = bool(torch.isfinite(image).all() and torch.isfinite(alphas).all()
                      and all(torch.isfinite(g).all() for g in grads))
        if not finite:
            return Observation(f"non-finite output or gradient on {backend}", None, False)
        out[backend] = (image, alphas, max((float(g.norm()) for g in grads), default=0.0))
    rgb_cpu, rgb_torch = out["cpu"][0][..., :3], out["torch"][0][..., :3]
    rel = float((rgb_cpu - rgb_torch).abs().max() / max(float(rgb_torch.abs().max()), 1e-12))
    ok = rel <= AGREE and (extra is None or extra(out))
    grad = max(out["cpu"][2], out["torch"][2])
    return Observation(f"finite on both backends; cpu vs torch {rel:.1e} of the peak; max gradient norm {grad:.3g}",
                       rel, ok)


def _with(**changes) -> dict[str, Tensor]:
    s = _scene()
    for key, fn in changes.items():
        s[key] = fn(s)
    return s


def _scale_ratio(s):
    scales = s["scales"].clone()
    scales[:, 2] = scales[:, 0] * 1e-6
    return scales


def _straddle(s):
    means = s["means"].clone()
    means[:5, 2] = torch.tensor([0.005, 0.01, 0.02, -0.01, 0.015])  # across the 0.01 m near plane
    return means


def _inside(s):
    means = s["means"].clone()
    means[:3] = torch.tensor([0.0, 0.0, 0.3])
    return means


def _one_tile() -> dict[str, Tensor]:
    n = 200_000
    g = torch.Generator().manual_seed(3)
    means = torch.zeros(n, 3)
    means[:, :2] = (torch.rand(n, 2, generator=g) - 0.5) * 0.02
    means[:, 2] = 1.0 + torch.rand(n, generator=g)
    return {"means": means, "quats": torch.randn(n, 4, generator=g), "scales": torch.full((n, 3), 0.003),
            "opacities": torch.full((n,), 0.05), "colors": torch.rand(n, 3, generator=g)}


def _huge_sh() -> dict[str, Tensor]:
    s = _scene()
    s["colors"] = torch.randn(len(s["means"]), 16, 3, generator=torch.Generator().manual_seed(1)) * 1e4
    return s


def cases() -> list[Case]:
    def case(name, expected, build, **kw):
        return Case(name, "renderer", expected, "cpu vs torch, relative to the peak", lambda: _compare(build(), **kw))

    return [
        case("scale ratio 1e-6", "finite; backends agree", lambda: _with(scales=_scale_ratio)),
        case("scales 1e-8", "finite; backends agree",
             lambda: _with(scales=lambda s: torch.full_like(s["scales"], 1e-8))),
        case("scales 1e3", "finite, every pixel covered; backends agree",
             lambda: _with(scales=lambda s: torch.full_like(s["scales"], 1e3)),
             extra=lambda out: bool((out["cpu"][1] > 0.99).all())),
        case("Gaussians straddling the near plane", "finite; backends agree", lambda: _with(means=_straddle)),
        case("camera inside a Gaussian", "finite; backends agree",
             lambda: _with(means=_inside, scales=lambda s: torch.where(torch.arange(len(s["scales"]))[:, None] < 3,
                                                                       2.0, s["scales"]))),
        case("opacity logits +-50", "finite; backends agree",
             lambda: _with(opacities=lambda s: torch.sigmoid(
                 torch.where(torch.arange(len(s["opacities"])) % 2 == 0, 50.0, -50.0)))),
        case("200k overlapping splats in one tile", "finite; backends agree", _one_tile, size=(16, 16)),
        case("SH coefficients of 1e4", "finite (colours clamped at 0); backends agree", _huge_sh, sh_degree=3),
        case("exponent overflow in the Gaussian weight", "finite (the weight underflows to 0); backends agree",
             lambda: _with(scales=lambda s: torch.full_like(s["scales"], 1e-20),
                           means=lambda s: s["means"] * torch.tensor([1.0, 1.0, 1.0]) + torch.tensor([0.3, 0.0, 0.0]))),
        Case("zero-norm quaternions", "renderer", "finite outputs and gradients, or a clear error naming the tensor",
             "-", _zero_quats),
    ]


def _zero_quats() -> Observation:
    from lhgs.render.validation import RenderInputError

    s = _scene()
    s["quats"][0] = 0.0
    try:
        _render(s, "cpu")
    except RenderInputError as err:
        ok = "quats" in str(err)
        return Observation(f"RenderInputError: {err}", None, ok)
    image, _, grads = _render(s, "cpu")
    finite = bool(torch.isfinite(image).all() and all(torch.isfinite(g).all() for g in grads))
    return Observation("rendered: outputs and gradients finite" if finite else "non-finite output or gradient", None,
                       finite)
