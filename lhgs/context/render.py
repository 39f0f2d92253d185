"""One render of a set of views of the model through the configured backend, with the extra
channels (depth, normals) that some module needs and nothing else; and ``RenderCall``, the one
call of a step that its first render and any term's own pass (``StepContext.rerender``) share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lhgs.model.base import Model, Renderables
from lhgs.render.backend.config import RendererConfig
from lhgs.render.backend.select import resolve_backend


@dataclass(frozen=True)
class Needs:
    """What the modules read of a render and of the priors; the trainer renders depth or normals,
    and loads priors, only when some module asks."""

    depth: bool = False  # ctx.render.depth
    normals: bool = False  # ctx.render.normals
    prior_depth: bool = False  # ctx.priors.depth
    prior_normal: bool = False  # ctx.priors.normal

    def __or__(self, other: Needs) -> Needs:
        return Needs(*(a or b for a, b in zip(
            (self.depth, self.normals, self.prior_depth, self.prior_normal),
            (other.depth, other.normals, other.prior_depth, other.prior_normal),
        )))


@dataclass
class Render:
    """One render of C views."""

    image: Tensor  # [C, H, W, 3] display (sRGB-encoded) colours, after the tone module
    raw_image: Tensor  # [C, H, W, 3] before the tone module
    alphas: Tensor  # [C, H, W, 1]
    depth: Tensor | None  # [C, H, W, 1] expected z-depth (metres), where a module asked for it
    normals: Tensor | None  # [C, H, W, 3] unit camera-frame normals (OpenCV axes), where asked
    meta: dict[str, Any]  # the renderer's meta: means2d (with .grad / .absgrad), radii, ...


def render_views(model: Model, viewmats: Tensor, Ks: Tensor, width: int, height: int,
                 backend: RendererConfig, sh_degree: int, needs: Needs = Needs(), absgrad: bool = False,
                 replace: dict[str, Tensor] | None = None) -> Render:
    """Render C views (``viewmats`` [C, 4, 4] OpenCV world-to-camera, ``Ks`` [C, 3, 3]) on black.

    The model gives the renderer's inputs (``Model.renderables``), in one group for all views or
    one per view for a model that decodes its Gaussians per view; the groups' renders are
    stacked in view order. The meta is the renderer's for one group (with the model's entries);
    with several, ``meta["groups"]`` lists them. The returned ``image`` is the raw render; the
    trainer applies the tone module to it. ``replace``: see ``GaussianModel.renderables``.
    """
    cpu = resolve_backend(backend.backend, viewmats.device) == "cpu"
    groups = model.renderables(viewmats, Ks, width, height, sh_degree, cpu, replace)
    renders = [_render_group(g, viewmats[g.views], Ks[g.views], width, height, backend, needs, absgrad) for g in groups]
    if len(renders) == 1:
        return renders[0]

    def stack(name: str) -> Tensor | None:
        parts = [getattr(r, name) for r in renders]
        return None if parts[0] is None else torch.cat(parts)

    image = stack("image")
    return Render(image=image, raw_image=image, alphas=stack("alphas"), depth=stack("depth"),
                  normals=stack("normals"), meta={"groups": [r.meta for r in renders]})


def _render_group(g: Renderables, viewmats: Tensor, Ks: Tensor, width: int, height: int, backend: RendererConfig,
                  needs: Needs, absgrad: bool) -> Render:
    out, alphas, meta = backend.render(
        g.means, g.quats, g.scales, g.opacities, g.colors, viewmats, Ks, width, height,
        sh_degree=g.sh_degree, render_mode="RGB+ED" if needs.depth else "RGB", absgrad=absgrad,
        render_normals=needs.normals,
    )
    meta.update(g.meta)
    image = out[..., :3]  # [C, H, W, 3]
    depth = out[..., 3:4] if needs.depth else None  # [C, H, W, 1] metres
    return Render(image=image, raw_image=image, alphas=alphas, depth=depth, normals=meta.get("normals"), meta=meta)


@dataclass(frozen=True)
class RenderCall:
    """The views of one step (``viewmats`` [C, 4, 4], ``Ks`` [C, 3, 3]) bound to the model, the
    backend and the step's SH degree; called with the channels wanted (and ``replace``)."""

    model: Model
    viewmats: Tensor
    Ks: Tensor
    width: int
    height: int
    backend: RendererConfig
    sh_degree: int

    def __call__(self, needs: Needs = Needs(), absgrad: bool = False,
                 replace: dict[str, Tensor] | None = None) -> Render:
        return render_views(self.model, self.viewmats, self.Ks, self.width, self.height, self.backend,
                            self.sh_degree, needs, absgrad, replace)
