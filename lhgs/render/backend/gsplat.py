"""Pass-through to gsplat's CUDA renderer (needs a CUDA device and ``gsplat`` installed).

Pinhole renders go to ``gsplat.rasterization`` whole (its fused projection and raster);
colours are evaluated by our SH code and any normals ride along as extra feature
channels of the same pass. Other camera models (equirect) use our projection and only
gsplat's ``rasterize_to_pixels`` kernel.
"""

from __future__ import annotations

from typing import Any

from torch import Tensor

from lhgs.render.features import FeatureLayout


def _gsplat() -> Any:
    try:
        import gsplat
    except ImportError as err:
        raise NotImplementedError(f"render backend 'gsplat' needs the gsplat package: {err}") from None
    return gsplat


def rasterize_to_pixels_gsplat(
    means2d: Tensor,  # [C, N, 2]
    conics: Tensor,  # [C, N, 3]
    colors: Tensor,  # [C, N, D]
    opacities: Tensor,  # [C, N]
    image_width: int,
    image_height: int,
    tile_size: int,
    isect_offsets: Tensor,  # [C, TH, TW] int32
    flatten_ids: Tensor,  # [M] int32
    backgrounds: Tensor | None = None,  # [C, D]
    absgrad: bool = False,
) -> tuple[Tensor, Tensor]:
    """gsplat's CUDA raster kernel behind our raster-backend signature."""
    return _gsplat().rasterize_to_pixels(
        means2d.contiguous(), conics.contiguous(), colors.contiguous(), opacities.contiguous(),
        image_width, image_height, tile_size, isect_offsets.contiguous(), flatten_ids.contiguous(),
        backgrounds=backgrounds, packed=False, absgrad=absgrad,
    )


def rasterize_pinhole_gsplat(
    means: Tensor,  # [N, 3]
    quats: Tensor,  # [N, 4]
    scales: Tensor,  # [N, 3]
    opacities: Tensor,  # [N]
    features: Tensor,  # [C, N, F] colour | normals (no depth channel)
    viewmats: Tensor,  # [C, 4, 4]
    Ks: Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    layout: FeatureLayout,
    backgrounds: Tensor | None,  # [C, F]
    near_plane: float,
    far_plane: float,
    eps2d: float,
    tile_size: int,
    absgrad: bool,
    rasterize_mode: str,
) -> tuple[Tensor, Tensor, dict]:
    """One ``gsplat.rasterization`` call: (rendered [C, H, W, F (+1 depth)], alphas, gsplat's meta).

    The depth channel is accumulated by gsplat ("RGB+D") and turned into "ED" by our
    ``split_features``, so every backend shares one definition of the expected depth.
    """
    mode = "RGB" if layout.depth is None else "RGB+D"
    if features.shape[-1] == 0:  # depth only: gsplat's "D" mode ignores the (dummy) colours
        mode, features = "D", features.new_zeros(features.shape[:-1] + (1,))
    return _gsplat().rasterization(
        means, quats, scales, opacities, features, viewmats, Ks, width, height,
        near_plane=near_plane, far_plane=far_plane, eps2d=eps2d, sh_degree=None, packed=False,
        tile_size=tile_size, backgrounds=backgrounds, render_mode=mode, absgrad=absgrad,
        rasterize_mode=rasterize_mode, camera_model="pinhole",
    )
