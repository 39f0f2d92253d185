"""One render of a set of views of the model through the configured backend, with the extra
channels (depth, normals) that some module needs and nothing else."""

from __future__ import annotations

from torch import Tensor

from lhgs.model.gaussians import GaussianModel
from lhgs.regularizer.base import Needs
from lhgs.render.backend_config import RendererConfig
from lhgs.render.backends import resolve_backend
from lhgs.render.normals import camera_centres
from lhgs.render.sh_fused import sh_colors
from lhgs.train.context import Render


def render_views(model: GaussianModel, viewmats: Tensor, Ks: Tensor, width: int, height: int,
                 backend: RendererConfig, sh_degree: int, needs: Needs = Needs(), absgrad: bool = False,
                 replace: dict[str, Tensor] | None = None) -> Render:
    """Render C views (``viewmats`` [C, 4, 4] OpenCV world-to-camera, ``Ks`` [C, 3, 3]) on black.

    On the compiled CPU backend the SH colours come from the fused kernel (``sh_fused``); the
    other backends evaluate SH inside the renderer, so the torch backend stays the reference for
    both. The returned ``image`` is the raw render; the trainer applies the tone module to it.
    ``replace`` renders with some activated tensors in place of the model's (``means``,
    ``quats``, ``scales``, ``opacities``; ``colors`` [N, 3] plain colours), as DNGaussian's depth
    passes do with detached or fixed ones.
    """
    given = replace or {}
    means, quats = given.get("means", model.means), given.get("quats", model.quats)
    scales, opacities = given.get("scales", model.scales), given.get("opacities", model.opacities)
    if "colors" in given:
        colors, degree = given["colors"], None
    elif resolve_backend(backend.backend, model.means.device) == "cpu":
        colors = sh_colors(model.params["sh0"], model.params["shN"], sh_degree, means, camera_centres(viewmats))
        degree = None  # [C, N, 3] plain colours
    else:
        colors, degree = model.colors, sh_degree
    out, alphas, meta = backend.render(
        means, quats, scales, opacities, colors, viewmats, Ks, width, height,
        sh_degree=degree, render_mode="RGB+ED" if needs.depth else "RGB", absgrad=absgrad,
        render_normals=needs.normals,
    )
    image = out[..., :3]  # [C, H, W, 3]
    depth = out[..., 3:4] if needs.depth else None  # [C, H, W, 1] metres
    return Render(image=image, raw_image=image, alphas=alphas, depth=depth, normals=meta.get("normals"), meta=meta)
