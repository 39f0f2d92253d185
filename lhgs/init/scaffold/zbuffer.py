"""Projection of a point set into a frame: a nearest-depth map for the overlap test, and the
visible points with the prior value each one pairs with, for the alignment fits."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np


@dataclass
class Projection:
    depth: np.ndarray  # [H, W] z-depth (metres) of the nearest point per pixel, inf where none
    pixel: np.ndarray  # [M] flat index of the pixel each visible point falls in
    uv: np.ndarray  # [M, 2] its sub-pixel position (pixel centres at integer + 0.5)
    cam: np.ndarray  # [M, 3] its camera-frame position (OpenCV axes, metres)
    normals: np.ndarray  # [M, 3] its plane normal in camera axes, NaN rows: no plane


def project_points(points_world: np.ndarray, normals_world: np.ndarray, viewmat: np.ndarray, K: np.ndarray, height: int,
                   width: int, tolerance: float) -> Projection:
    """Project ``points_world`` [N, 3] with unit ``normals_world`` [N, 3] (NaN rows: no plane)
    through the OpenCV world-to-camera ``viewmat`` [4, 4] and intrinsics ``K`` [3, 3]. A point is
    visible when it is within (1 + tolerance) of its pixel's nearest depth."""
    # The rotation stays numpy's matrix product (its rounding is the reference); translation,
    # projection and z-buffer run in one compiled pass instead of a dozen [N, 3] temporaries.
    rotated = np.ascontiguousarray(points_world @ viewmat[:3, :3].T)
    depth = np.full(height * width, np.inf, dtype=np.float64)
    index, pixel, uv, cam = _zbuffer_kernel(rotated, np.asarray(viewmat[:3, 3], np.float64), np.asarray(K, np.float64),
                                            height, width, float(tolerance), depth)
    normals = normals_world[index] @ viewmat[:3, :3].T
    return Projection(depth.reshape(height, width), pixel, uv, cam, normals)


@numba.njit(cache=True)
def _zbuffer_kernel(rotated, trans, K, height, width, tolerance, depth):
    """Camera positions rotated [N, 3] + trans [3] (metres) through K [3, 3]: fills the nearest
    z-depth ``depth`` [H * W] and returns, for the visible points in input order, their index
    [M], flat pixel [M], sub-pixel uv [M, 2] and camera position [M, 3]."""
    n = rotated.shape[0]
    # The points in front and inside the image, compacted as found: most of a scaffold lies
    # outside any one frame, and the visibility pass then reads only these.
    index, pixel, uv, cam = np.empty(n, np.int64), np.empty(n, np.int64), np.empty((n, 2)), np.empty((n, 3))
    count = 0
    for m in range(n):
        x, y, z = rotated[m, 0] + trans[0], rotated[m, 1] + trans[1], rotated[m, 2] + trans[2]
        if not z > 1e-9:
            continue
        u, v = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]
        col, row = np.floor(u), np.floor(v)
        if not (col >= 0 and col < width and row >= 0 and row < height):
            continue
        index[count], pixel[count] = m, int(row) * width + int(col)
        cam[count, 0], cam[count, 1], cam[count, 2], uv[count, 0], uv[count, 1] = x, y, z, u, v
        depth[pixel[count]] = min(depth[pixel[count]], z)
        count += 1
    visible = 0
    for c in range(count):
        if cam[c, 2] <= depth[pixel[c]] * (1.0 + tolerance):
            index[visible], pixel[visible] = index[c], pixel[c]
            cam[visible, 0], cam[visible, 1], cam[visible, 2], uv[visible, 0], uv[visible, 1] = (
                cam[c, 0], cam[c, 1], cam[c, 2], uv[c, 0], uv[c, 1])
            visible += 1
    return index[:visible], pixel[:visible], uv[:visible], cam[:visible]


def pair_with_prior(proj: Projection, K: np.ndarray, prior: np.ndarray, positive: np.ndarray,
                    prior_normals: np.ndarray | None, min_incidence_cos: float,
                    min_normal_cos: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The visible points of ``proj`` [M] that pair with a frame's ``prior`` [H, W] (positive where
    ``positive`` [H, W]): their flat pixel [M'], paired prior value [M'] and surface z-depth [M']
    (metres), in ``proj``'s order.

    A point with a plane pairs the depth where its tangent plane meets its pixel's centre ray
    with the prior at that pixel; a point without one, or whose plane meets that ray with
    |n . d| <= ``min_incidence_cos``, pairs its own depth with the prior interpolated at its
    sub-pixel position (four positive neighbours needed). With ``prior_normals`` [H * W, 3], a
    plane point whose normal has a cosine below ``min_normal_cos`` with its pixel's prior normal
    pairs with nothing: it lies on another surface than the pixel (across a corner or an
    occlusion edge).

    Sliding a point along its plane to the pixel centre is exact for planes, whereas
    interpolating the prior is biased the same way in every frame (depth is convex in pixel
    coordinates) and the bias accumulates over a sweep.
    """
    count = len(proj.pixel)
    pixel, value, depth = np.empty(count, np.int64), np.empty(count), np.empty(count)
    check = prior_normals is not None
    normals = np.ascontiguousarray(prior_normals, np.float64) if check else np.zeros((0, 3))
    shape = np.array([prior.shape], np.int64)
    count = _pair_kernel(proj.pixel, proj.uv, proj.cam, np.ascontiguousarray(proj.normals), np.asarray(K, np.float64),
                         np.ascontiguousarray(prior, np.float64)[None], np.ascontiguousarray(positive)[None], shape,
                         normals, check, float(min_incidence_cos), float(min_normal_cos), pixel, value, depth)
    return pixel[:count], value[:count], depth[:count]


# Compiled: numpy's version (centre rays, two dot products, a bilinear pass over every point,
# five selections) made some thirty [M] temporaries, about 3 ms a frame at 18k points. The
# arithmetic is those array expressions' in their order, so the pairs are the same bit for bit
# (tests/init/scaffold/test_init_zbuffer.py).
@numba.njit(cache=True, error_model="numpy")  # a zero n . d gives inf or NaN, as in numpy
def _pair_kernel(pixel, uv, cam, normals, K, prior, positive, shape, prior_normals, check, min_cos, min_normal_cos,
                 out_pixel, out_value, out_depth):
    """Writes the pairs of points at flat ``pixel`` [M], sub-pixel ``uv`` [M, 2], camera position
    ``cam`` [M, 3] with plane ``normals`` [M, 3] (NaN: none) to ``out_*`` [M] and returns their
    count; ``prior`` and ``positive`` are [1, H, W], ``shape`` [1, 2]."""
    width = shape[0, 1]
    count = 0
    for m in range(pixel.size):
        p = pixel[m]
        row, col = p // width, p % width
        rx, ry = (col + 0.5 - K[0, 2]) / K[0, 0], (row + 0.5 - K[1, 2]) / K[1, 1]
        n_dot_r = normals[m, 0] * rx + normals[m, 1] * ry + normals[m, 2] * 1.0
        centre = (normals[m, 0] * cam[m, 0] + normals[m, 1] * cam[m, 1] + normals[m, 2] * cam[m, 2]) / n_dot_r
        if np.abs(n_dot_r) / np.sqrt(rx * rx + ry * ry + 1.0) > min_cos and centre > 0 and np.isfinite(centre):
            value, ok, depth = prior[0, row, col], positive[0, row, col], centre
            if check:
                cos = (normals[m, 0] * prior_normals[p, 0] + normals[m, 1] * prior_normals[p, 1]
                       + normals[m, 2] * prior_normals[p, 2])
                ok = ok and not cos < min_normal_cos
        else:
            value, ok = bilinear_at(prior, positive, shape, 0, uv[m, 0], uv[m, 1])
            depth = cam[m, 2]
        if ok:
            out_pixel[count], out_value[count], out_depth[count] = p, value, depth
            count += 1
    return count


def sample_bilinear(image: np.ndarray, valid: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples [M] of ``image`` [H, W] at sub-pixel ``uv`` [M, 2], and a mask [M] of those
    whose four neighbours are all ``valid`` [H, W], so that no invalid value leaks in."""
    return sample_bilinear_stack(image[None], valid[None], np.array([image.shape]), np.zeros(len(uv), np.int64), uv)


def sample_bilinear_stack(images: np.ndarray, valid: np.ndarray, shapes: np.ndarray, frame: np.ndarray,
                          uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sample_bilinear`` of many images at once: sample m of ``images`` [F, H, W] (each padded
    from its own size ``shapes`` [F, 2] (H, W)) in image ``frame`` [M] at ``uv`` [M, 2]; a
    non-finite ``uv`` gives NaN, not valid."""
    value, ok = np.empty(len(frame)), np.empty(len(frame), bool)
    _bilinear_kernel(images, valid, np.asarray(shapes, np.int64), np.asarray(frame, np.int64),
                     np.asarray(uv, np.float64), value, ok)
    return value, ok


# Compiled: the metric scale search samples about 250k points per pass, 130 passes a run, and
# numpy's dozen full-length temporaries per pass cost 15 times this loop (docs/benchmarks.md).
@numba.njit(cache=True, parallel=True)
def _bilinear_kernel(images, valid, shapes, frame, uv, value, ok):
    """Writes ``value`` [M] and ``ok`` [M] for images [F, H, W], valid [F, H, W], shapes [F, 2],
    frame [M], uv [M, 2] (pixels, centres at +0.5)."""
    for m in numba.prange(frame.size):
        value[m], ok[m] = bilinear_at(images, valid, shapes, frame[m], uv[m, 0], uv[m, 1])


@numba.njit(cache=True, inline="always")
def bilinear_at(images, valid, shapes, f, u, v):
    """(value, ok) of image ``f`` of ``images`` [F, H, W] at pixel position (u, v), for compiled
    callers; NaN and not ok at a non-finite position."""
    if not (np.isfinite(u) and np.isfinite(v)):
        return np.nan, False
    height, width = shapes[f, 0], shapes[f, 1]
    # Positions clamp to the border pixels' centres; the 2 x 2 cell stays inside the image.
    x = min(max(u - 0.5, 0.0), width - 1.0)
    y = min(max(v - 0.5, 0.0), height - 1.0)
    x0 = min(max(int(np.floor(x)), 0), max(width - 2, 0))
    y0 = min(max(int(np.floor(y)), 0), max(height - 2, 0))
    x1, y1 = min(x0 + 1, width - 1), min(y0 + 1, height - 1)
    fx, fy = x - x0, y - y0
    value = ((1 - fx) * (1 - fy) * images[f, y0, x0] + fx * (1 - fy) * images[f, y0, x1]
             + (1 - fx) * fy * images[f, y1, x0] + fx * fy * images[f, y1, x1])
    return value, valid[f, y0, x0] and valid[f, y0, x1] and valid[f, y1, x0] and valid[f, y1, x1]


def fill_gaps(depth: np.ndarray) -> np.ndarray:
    """Nearest depth over each 3x3 neighbourhood of ``depth`` [H, W] (inf = empty).

    Points lifted from a neighbouring view land about one per pixel, leaving single-pixel
    gaps from rounding; filling them keeps those gaps from counting as newly observed.
    """
    return cv2.erode(depth.astype(np.float32), np.ones((3, 3), np.uint8),
                     borderType=cv2.BORDER_REPLICATE).astype(np.float64)
