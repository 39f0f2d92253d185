"""The analytic ray caster: renders one view of a Scene in linear radiance, with
supersampled colour, centre-sample ground truth and soft shadows from area lights.

Colour averages ``spp`` stratified samples per pixel; depth, normals and object ids come
from one extra ray through the pixel centre, so ground truth is never an average across
an edge. Pixels are processed in chunks of rows so that memory stays bounded at any
resolution (1024x1024 x 16 spp included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lhgs.data.capture import Intrinsics
from lhgs.geometry.convention import GL_TO_CV
from lhgs.synth.room.raycast import closest_hit, occluded
from lhgs.synth.room.scene import AreaLight, Scene

# Shadow rays start this far off the surface (metres) so they do not hit it again.
SHADOW_OFFSET_M = 1e-3
# A shadow ray counts as blocked only before this fraction of the way to the light sample:
# the sample lies on a surface of its own (a window pane, a lamp).
SHADOW_T_MAX = 0.999


@dataclass
class ViewRender:
    radiance: np.ndarray  # [H, W, 3] float32 linear radiance, mean over the supersamples
    depth_z_m: np.ndarray  # [H, W] float32 z-depth along the camera axis (centre sample); 0: no hit
    normal_gl: np.ndarray  # [H, W, 3] float32 unit normals, camera frame (OpenGL axes), facing the camera
    object_id: np.ndarray  # [H, W] int32 index into scene.primitives; -1: no hit


def sample_offsets(spp: int) -> np.ndarray:
    """[spp, 2] stratified sub-pixel offsets in [0, 1)^2 on a sqrt(spp) x sqrt(spp) grid."""
    n = math.isqrt(spp)
    if n * n != spp:
        raise ValueError(f"samples per pixel must be a square number (4, 9, 16, ...), got {spp}")
    g = (np.arange(n, dtype=np.float32) + 0.5) / n
    sx, sy = np.meshgrid(g, g)
    return np.stack([sx.ravel(), sy.ravel()], axis=-1)


def light_fractions(spp: int) -> np.ndarray:
    """[spp, 2] the position on every area light used by each supersample.

    The same stratified grid as the pixel offsets, but permuted so that a sample's place in
    the pixel and its place on the light are decorrelated (no diagonal shadow banding).
    """
    cells = sample_offsets(spp)
    # A stride coprime with spp visits every cell exactly once.
    stride = next(k for k in range(spp // 2 + 1, 2 * spp + 2) if math.gcd(k, spp) == 1)
    return cells[(np.arange(spp) * stride) % spp]


def camera_rays(c2w_gl: np.ndarray, intrinsics: Intrinsics, pix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world [4, 4] (OpenGL) and pixel positions [M, 2] (u, v; a pixel's centre is
    at col + 0.5) -> world rays o, d [3, M]. Directions have unit OpenCV camera z, so the
    ray parameter of a hit is its z-depth in metres."""
    R_cv = (np.asarray(c2w_gl, dtype=np.float64)[:3, :3] @ GL_TO_CV).astype(np.float32)
    x = (pix[:, 0] - intrinsics.cx) / intrinsics.fx
    y = (pix[:, 1] - intrinsics.cy) / intrinsics.fy
    d_cam = np.stack([x, y, np.ones_like(x)]).astype(np.float32)
    o = np.repeat(np.asarray(c2w_gl, dtype=np.float32)[:3, 3:4], pix.shape[0], axis=1)
    return o, R_cv @ d_cam


def _surface(scene: Scene, p: np.ndarray, d: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hit points p [3, M], ray directions d [3, M], primitive ids [M] (all hits) ->
    (unit normals facing the ray origin [3, M], reflectance [3, M], emission [3, M])."""
    m = ids.shape[0]
    normal = np.zeros((3, m), dtype=np.float32)
    albedo = np.zeros((3, m), dtype=np.float32)
    emission = np.zeros((3, m), dtype=np.float32)
    prims = scene.primitives
    for i in np.unique(ids):
        sel = np.flatnonzero(ids == i)
        prim, mat = prims[i], scene.materials[prims[i].material]
        normal[:, sel] = prim.normal_at(p[:, sel])
        colour = np.broadcast_to(np.float32(mat.albedo), (sel.size, 3))
        if mat.texture is not None:
            colour = colour * mat.texture.sample(prim.uv_at(p[:, sel]))
        albedo[:, sel] = colour.T
        emission[:, sel] = np.float32(mat.emission)[:, None]
    facing = np.where(np.einsum("ij,ij->j", normal, d) > 0, -1.0, 1.0).astype(np.float32)
    return normal * facing, albedo, emission


def _direct_light(scene: Scene, light: AreaLight, frac: np.ndarray, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Irradiance [M] at points p [3, M] with normals n [3, M] from one point, at fractions
    ``frac`` [2] across ``light``, of that light, including its shadow test."""
    q = light.point(float(frac[0]), float(frac[1]))[:, None]
    w = q - p
    dist2 = np.einsum("ij,ij->j", w, w)
    inv_dist = 1.0 / np.sqrt(dist2)
    cos_p = np.einsum("ij,ij->j", n, w) * inv_dist
    cos_l = -(light.normal @ w) * inv_dist
    lit = np.flatnonzero((cos_p > 0) & (cos_l > 0))
    irradiance = np.zeros(p.shape[1], dtype=np.float32)
    if lit.size:
        start = p[:, lit] + np.float32(SHADOW_OFFSET_M) * n[:, lit]
        blocked = occluded(scene.occluders, start, q - start, SHADOW_T_MAX)
        geometry = cos_p[lit] * cos_l[lit] / dist2[lit] * np.float32(light.area_m2)
        irradiance[lit] = np.where(blocked, 0.0, geometry)
    return irradiance


def shade(scene: Scene, o: np.ndarray, d: np.ndarray, sample: int, spp: int) -> np.ndarray:
    """Rays o, d [3, M], all with supersample index ``sample`` -> linear radiance [3, M]."""
    t, ids = closest_hit(scene.primitives, o, d)
    radiance = np.zeros(o.shape, dtype=np.float32)
    hit = np.flatnonzero(ids >= 0)
    if hit.size == 0:
        return radiance
    p = o[:, hit] + t[hit] * d[:, hit]
    n, albedo, emission = _surface(scene, p, d[:, hit], ids[hit])
    frac = light_fractions(spp)[sample]
    irradiance = np.zeros((3, hit.size), dtype=np.float32)
    for light in scene.lights:
        irradiance += np.float32(light.radiance)[:, None] * _direct_light(scene, light, frac, p, n)
    # Lambertian: reflected radiance = albedo / pi * irradiance.
    reflected = albedo * (irradiance / np.float32(math.pi) + np.float32(scene.ambient)[:, None])
    radiance[:, hit] = reflected + emission
    return radiance


def _ground_truth(scene: Scene, c2w_gl: np.ndarray, intrinsics: Intrinsics,
                  pix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel centres [M, 2] -> (z-depth [M], camera-frame OpenGL normals [M, 3], ids [M])."""
    o, d = camera_rays(c2w_gl, intrinsics, pix)
    t, ids = closest_hit(scene.primitives, o, d)
    hit = ids >= 0
    normal_world = np.zeros((3, ids.shape[0]), dtype=np.float32)
    if hit.any():
        p = o[:, hit] + t[hit] * d[:, hit]
        normal_world[:, hit] = _surface(scene, p, d[:, hit], ids[hit])[0]
    R_gl = np.asarray(c2w_gl, dtype=np.float32)[:3, :3]
    return np.where(hit, t, 0.0).astype(np.float32), (R_gl.T @ normal_world).T, ids


def render_view(scene: Scene, c2w_gl: np.ndarray, intrinsics: Intrinsics, spp: int = 4,
                chunk_rays: int = 1 << 16) -> ViewRender:
    """Render the view with true camera-to-world ``c2w_gl`` [4, 4] (OpenGL axes, metres)."""
    W, H = intrinsics.width, intrinsics.height
    offsets = sample_offsets(spp)
    radiance = np.zeros((H, W, 3), dtype=np.float32)
    depth = np.zeros((H, W), dtype=np.float32)
    normal = np.zeros((H, W, 3), dtype=np.float32)
    ids = np.zeros((H, W), dtype=np.int32)
    rows_per_chunk = max(1, chunk_rays // W)
    cols = np.arange(W, dtype=np.float32)
    for r0 in range(0, H, rows_per_chunk):
        rows = np.arange(r0, min(H, r0 + rows_per_chunk), dtype=np.float32)
        gu, gv = np.meshgrid(cols, rows)
        corner = np.stack([gu.ravel(), gv.ravel()], axis=-1)  # [M, 2] pixel top-left corners
        block = slice(r0, r0 + rows.size)
        z, n, i = _ground_truth(scene, c2w_gl, intrinsics, corner + 0.5)
        depth[block], normal[block], ids[block] = (a.reshape(rows.size, W, *a.shape[1:]) for a in (z, n, i))
        total = np.zeros((3, corner.shape[0]), dtype=np.float32)
        for k in range(spp):
            o, d = camera_rays(c2w_gl, intrinsics, corner + offsets[k])
            total += shade(scene, o, d, k, spp)
        radiance[block] = (total / np.float32(spp)).T.reshape(rows.size, W, 3)
    return ViewRender(radiance, depth, normal, ids)
