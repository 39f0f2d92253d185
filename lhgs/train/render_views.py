"""One render of a set of views of the model through the configured backend, with the extra
channels (depth, normals) that some module needs and nothing else."""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.model.base import Model, Renderables
from lhgs.regularizer.base import Needs
from lhgs.render.backend.config import RendererConfig
from lhgs.render.backend.select import resolve_backend
from lhgs.train.context import Render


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
