"""One render of a set of views of the model through the configured backend, with the extra
channels (depth, normals) that some module needs and nothing else."""

from __future__ import annotations

from torch import Tensor

from lhgs.model.gaussians import GaussianModel
from lhgs.regularizer.base import Needs
from lhgs.render.backend_config import RendererConfig
from lhgs.train.context import Render


def render_views(model: GaussianModel, viewmats: Tensor, Ks: Tensor, width: int, height: int,
                 backend: RendererConfig, sh_degree: int, needs: Needs = Needs(), absgrad: bool = False) -> Render:
    """Render C views (``viewmats`` [C, 4, 4] OpenCV world-to-camera, ``Ks`` [C, 3, 3]) on black.

    The returned ``image`` is the raw render; the trainer applies the tone module to it.
    """
    colors, alphas, meta = backend.render(
        model.means, model.quats, model.scales, model.opacities, model.colors, viewmats, Ks, width, height,
        sh_degree=sh_degree, render_mode="RGB+ED" if needs.depth else "RGB", absgrad=absgrad,
        render_normals=needs.normals,
    )
    image = colors[..., :3]  # [C, H, W, 3]
    depth = colors[..., 3:4] if needs.depth else None  # [C, H, W, 1] metres
    return Render(image=image, raw_image=image, alphas=alphas, depth=depth, normals=meta.get("normals"), meta=meta)
