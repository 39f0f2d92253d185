"""The renderer's one entry point, ``rasterize``, with gsplat's ``rasterization`` conventions.

Flow: validate -> view-dependent colours (SH) and optional camera-frame normals -> one
projection (pinhole or equirect, differentiable) -> one feature tensor
[colour | normal | depth] -> tile binning -> one raster pass on the chosen backend ->
split into the image, the depth channel and the normal map. Projection and binning are
torch, except on backend "cpu": it bins with compiled code and projects pinhole cameras
with the compiled twin of the torch projection (same numerics; torch again when ``Ks``
needs a gradient). With backend "gsplat" and a pinhole camera, projection and raster are gsplat's own fused
CUDA path instead.
"""

from __future__ import annotations

from typing import Any

from torch import Tensor

from lhgs.render.backend.select import rasterizer, resolve_backend
from lhgs.render.camera import equirect
from lhgs.render.camera.covariance import covariance_3d, quat_to_rotmat
from lhgs.render.camera.footprint import Projected
from lhgs.render.camera.pinhole import project_pinhole, world_to_camera
from lhgs.render.colour.normals import camera_centres, camera_normals
from lhgs.render.colour.normals_fused import camera_normals_fused
from lhgs.render.colour.sh import sh_to_rgb
from lhgs.render.cpu.projection import project_pinhole_cpu
from lhgs.render.cpu.tiles import isect_tiles_cpu
from lhgs.render.features import FeatureLayout, compose_features, split_features
from lhgs.render.tiles import TILE_SIZE, isect_offset_encode, isect_tiles, tile_grid
from lhgs.render.validation import (
    BACKENDS,
    CAMERA_MODELS,
    RASTERIZE_MODES,
    RENDER_MODES,
    check_inputs,
    check_option,
)


def rasterize(
    means: Tensor,  # [N, 3] world, metres
    quats: Tensor,  # [N, 4] (w, x, y, z), need not be unit
    scales: Tensor,  # [N, 3] activated, metres
    opacities: Tensor,  # [N] activated, in [0, 1]
    colors: Tensor,  # [(C,) N, D] features, or [(C,) N, K, 3] SH coefficients with sh_degree
    viewmats: Tensor,  # [C, 4, 4] world-to-camera, OpenCV axes
    Ks: Tensor,  # [C, 3, 3] pixels (ignored by "equirect")
    width: int,
    height: int,
    near_plane: float = 0.01,  # metres; gsplat's default
    far_plane: float = 1e10,  # metres; gsplat's default (no far culling in practice)
    eps2d: float = 0.3,  # pixels^2 added to the 2D covariance (gsplat / 3DGS low-pass filter)
    sh_degree: int | None = None,  # None: ``colors`` are plain features
    backgrounds: Tensor | None = None,  # [C, D] colour behind the splats; None: black
    render_mode: str = "RGB",  # "RGB", "D", "ED", "RGB+D", "RGB+ED"
    absgrad: bool = False,  # fill meta["means2d"].absgrad after backward (AbsGS)
    rasterize_mode: str = "classic",  # "antialiased": Mip-Splatting opacity compensation
    camera_model: str = "pinhole",  # or "equirect" (2:1 panoramas)
    backend: str = "auto",  # "auto", "cpu", "torch", "gsplat"
    render_normals: bool = False,  # also render meta["normals"] [C, H, W, 3]
) -> tuple[Tensor, Tensor, dict[str, Any]]:
    """Render C views of N Gaussians: (colors [C, H, W, X], alphas [C, H, W, 1], meta).

    X is D for "RGB", 1 for "D"/"ED", D + 1 for "RGB+D"/"RGB+ED" (depth last). Depth is
    the camera z (pinhole) or the range |p| (equirect), in metres; "ED" divides the
    accumulated depth by max(alpha, 1e-10). ``meta["normals"]`` holds per-pixel unit
    normals in the camera frame (OpenCV axes), 0 where nothing was rendered.
    """
    for name, value, allowed in (
        ("render_mode", render_mode, RENDER_MODES), ("camera_model", camera_model, CAMERA_MODELS),
        ("backend", backend, BACKENDS), ("rasterize_mode", rasterize_mode, RASTERIZE_MODES),
    ):
        check_option(name, value, allowed)
    check_inputs(means, quats, scales, opacities, colors, viewmats, Ks, width, height, sh_degree, backgrounds)
    backend = resolve_backend(backend, means.device)

    compiled = backend == "cpu" and camera_model == "pinhole" and not Ks.requires_grad
    # The compiled projection and normals build their own rotations; torch's are only needed otherwise.
    rotmats = None if compiled else quat_to_rotmat(quats)  # [N, 3, 3]
    rgb = _view_colors(colors, sh_degree, means, viewmats)  # [C, N, D]
    normals = None  # [C, N, 3]
    if render_normals:
        normals = (camera_normals_fused(quats, scales, means, viewmats) if compiled
                   else camera_normals(rotmats, scales, means, viewmats))
    layout = FeatureLayout.of(render_mode, rgb.shape[-1], render_normals)
    if backend == "gsplat" and camera_model == "pinhole":
        return _render_gsplat(
            means, quats, scales, opacities, rgb, normals, viewmats, Ks, width, height, layout,
            backgrounds, near_plane, far_plane, eps2d, absgrad, rasterize_mode,
        )

    antialiased = rasterize_mode == "antialiased"
    if compiled:
        proj = project_pinhole_cpu(means, quats, scales, opacities, viewmats, Ks, width, height, near_plane, far_plane,
                                   eps2d, antialiased)
    else:
        proj = _project_torch(means, rotmats, scales, opacities, viewmats, Ks, width, height, near_plane, far_plane,
                              eps2d, antialiased, camera_model)
    features, bg = compose_features(layout, proj.depths, rgb, normals, proj.depths, backgrounds)
    if proj.means2d.requires_grad:
        proj.means2d.retain_grad()

    raster_in = proj
    if camera_model == "equirect":
        raster_in, features = equirect.wrap_seam(proj, width), equirect.repeat_copies(features)
    tile_width, tile_height = tile_grid(width, height)
    C = viewmats.shape[0]
    tiles_per_gauss, isect_ids, flatten_ids, isect_offsets = _bin_tiles(backend, raster_in, tile_width, tile_height)
    rendered, alphas = rasterizer(backend)(
        raster_in.means2d, raster_in.conics, features, raster_in.opacities, width, height, TILE_SIZE,
        isect_offsets, flatten_ids, bg, absgrad=absgrad,
    )
    if camera_model == "equirect":
        tiles_per_gauss = equirect.fold_copies(tiles_per_gauss)
        if absgrad and proj.means2d.requires_grad:
            _fold_absgrad_on_backward(proj.means2d, raster_in.means2d)
    image, normal_map = split_features(layout, rendered, alphas)
    meta = {
        "means2d": proj.means2d, "radii": proj.radii, "depths": proj.depths, "conics": proj.conics,
        "opacities": proj.opacities, "tiles_per_gauss": tiles_per_gauss, "isect_ids": isect_ids,
        "flatten_ids": flatten_ids, "isect_offsets": isect_offsets, "width": width, "height": height,
        "n_cameras": C, "tile_size": TILE_SIZE, "tile_width": tile_width, "tile_height": tile_height,
    }
    return image, alphas, _finish_meta(meta, proj.radii, normal_map, backend, camera_model)


def _project_torch(
    means, rotmats, scales, opacities, viewmats, Ks, width, height, near_plane, far_plane, eps2d, antialiased,
    camera_model,
) -> Projected:
    """The torch projection (the twin of the compiled one; also differentiable in ``Ks``)."""
    means_c, covars_c = world_to_camera(means, covariance_3d(rotmats, scales), viewmats)
    if camera_model == "pinhole":
        return project_pinhole(means_c, covars_c, opacities, Ks, width, height, near_plane, far_plane, eps2d,
                               antialiased)
    return equirect.project_equirect(means_c, covars_c, opacities, width, height, near_plane, far_plane, eps2d,
                                     antialiased)


def _bin_tiles(backend: str, proj: Projected, tile_width: int,
               tile_height: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(tiles_per_gauss, isect_ids, flatten_ids, isect_offsets): compiled for backend "cpu", else torch."""
    if backend == "cpu":
        return isect_tiles_cpu(proj.means2d, proj.radii, proj.depths, TILE_SIZE, tile_width, tile_height)
    tiles_per_gauss, isect_ids, flatten_ids = isect_tiles(proj.means2d, proj.radii, proj.depths, TILE_SIZE,
                                                          tile_width, tile_height)
    isect_offsets = isect_offset_encode(isect_ids, proj.radii.shape[0], tile_width, tile_height)
    return tiles_per_gauss, isect_ids, flatten_ids, isect_offsets


def _view_colors(colors: Tensor, sh_degree: int | None, means: Tensor, viewmats: Tensor) -> Tensor:
    """Per-camera colours or features [C, N, D]; SH are evaluated from each camera centre."""
    C = viewmats.shape[0]
    per_camera = colors.dim() == (4 if sh_degree is not None else 3)
    if not per_camera:
        colors = colors[None].expand((C,) + colors.shape)
    if sh_degree is None:
        return colors
    return sh_to_rgb(sh_degree, colors, means, camera_centres(viewmats))


def _render_gsplat(
    means, quats, scales, opacities, rgb, normals, viewmats, Ks, width, height, layout,
    backgrounds, near_plane, far_plane, eps2d, absgrad, rasterize_mode,
) -> tuple[Tensor, Tensor, dict[str, Any]]:
    from lhgs.render.backend.gsplat import rasterize_pinhole_gsplat

    no_depth = FeatureLayout(layout.n_color, layout.with_normals, None)
    features, bg = compose_features(no_depth, opacities[None].expand(rgb.shape[0], -1), rgb, normals, None, backgrounds)
    rendered, alphas, meta = rasterize_pinhole_gsplat(
        means, quats, scales, opacities, features, viewmats, Ks, width, height, layout, bg,
        near_plane, far_plane, eps2d, TILE_SIZE, absgrad, rasterize_mode,
    )
    if meta["means2d"].requires_grad:
        meta["means2d"].retain_grad()
    image, normal_map = split_features(layout, rendered, alphas)
    return image, alphas, _finish_meta(dict(meta), meta["radii"], normal_map, "gsplat", "pinhole")


def _finish_meta(meta: dict, radii: Tensor, normal_map: Tensor | None, backend: str, camera_model: str) -> dict:
    meta.update(visible=(radii > 0).all(dim=-1), backend=backend, camera_model=camera_model)
    if normal_map is not None:
        meta["normals"] = normal_map
    return meta


def _fold_absgrad_on_backward(means2d: Tensor, wrapped: Tensor) -> None:
    """Once backward reaches ``means2d`` [C, N, 2], sum its seam copies' absgrad [C, 3N, 2] into it.

    The hook fires after every consumer of ``wrapped`` (the raster) has run its backward,
    so ``wrapped.absgrad`` is complete by then.
    """

    def hook(grad: Tensor) -> None:
        means2d.absgrad = equirect.fold_copies(wrapped.absgrad)

    means2d.register_hook(hook)
