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


def project_points(points_world: np.ndarray, normals_world: np.ndarray, viewmat: np.ndarray, K: np.ndarray, height: int, width: int, tolerance: float) -> Projection:
    """Project ``points_world`` [N, 3] with unit ``normals_world`` [N, 3] (NaN rows: no plane)
    through the OpenCV world-to-camera ``viewmat`` [4, 4] and intrinsics ``K`` [3, 3]. A point is
    visible when it is within (1 + tolerance) of its pixel's nearest depth."""
    # The rotation stays numpy's matrix product (its rounding is the reference); translation,
    # projection and z-buffer run in one compiled pass instead of a dozen [N, 3] temporaries.
    rotated = np.ascontiguousarray(points_world @ viewmat[:3, :3].T)
    depth = np.full(height * width, np.inf, dtype=np.float64)
    index, pixel, uv, cam = _zbuffer_kernel(rotated, np.asarray(viewmat[:3, 3], np.float64), np.asarray(K, np.float64), height, width, float(tolerance), depth)
    normals = normals_world[index] @ viewmat[:3, :3].T
    return Projection(depth.reshape(height, width), pixel, uv, cam, normals)


@numba.njit(cache=True)
def _zbuffer_kernel(rotated, trans, K, height, width, tolerance, depth):
    """Camera positions rotated [N, 3] + trans [3] (metres) through K [3, 3]: fills the nearest
    z-depth ``depth`` [H * W] and returns, for the visible points in input order, their index
    [M], flat pixel [M], sub-pixel uv [M, 2] and camera position [M, 3]."""
    n = rotated.shape[0]
    cam, uv = np.empty((n, 3)), np.empty((n, 2))
    pixel = np.full(n, -1, np.int64)  # -1: behind the camera or outside the image
    for m in range(n):
        x, y, z = rotated[m, 0] + trans[0], rotated[m, 1] + trans[1], rotated[m, 2] + trans[2]
        if not z > 1e-9:
            continue
        u, v = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]
        col, row = np.floor(u), np.floor(v)
        if not (col >= 0 and col < width and row >= 0 and row < height):
            continue
        pixel[m] = int(row) * width + int(col)
        cam[m, 0], cam[m, 1], cam[m, 2], uv[m, 0], uv[m, 1] = x, y, z, u, v
        depth[pixel[m]] = min(depth[pixel[m]], z)
    index = np.empty(n, np.int64)
    count = 0
    for m in range(n):
        if pixel[m] >= 0 and cam[m, 2] <= depth[pixel[m]] * (1.0 + tolerance):
            index[count] = m
            count += 1
    index = index[:count]
    return index, pixel[index], uv[index], cam[index]


def centre_depths(proj: Projection, K: np.ndarray, width: int, min_cos: float) -> np.ndarray:
    """[M] z-depth (metres) where each point's tangent plane meets its pixel's centre ray; NaN for
    points without a plane or whose tangent plane that ray meets with |n . d| <= min_cos.

    A point lands off its pixel's centre, where the prior is sampled; sliding it along its plane
    to the centre is exact for planes, whereas interpolating the prior is biased the same way in
    every frame (depth is convex in pixel coordinates) and the bias accumulates over a sweep.
    """
    rows, cols = np.divmod(proj.pixel, width)
    rays = np.stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(cols))], axis=1)
    n_dot_r = (proj.normals * rays).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        depth = (proj.normals * proj.cam).sum(1) / n_dot_r
        stable = np.abs(n_dot_r) / np.linalg.norm(rays, axis=1) > min_cos
    return np.where(stable & (depth > 0), depth, np.nan)


def sample_bilinear(image: np.ndarray, valid: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples [M] of ``image`` [H, W] at sub-pixel ``uv`` [M, 2], and a mask [M] of those
    whose four neighbours are all ``valid`` [H, W], so that no invalid value leaks in."""
    return sample_bilinear_stack(image[None], valid[None], np.array([image.shape]), np.zeros(len(uv), np.int64), uv)


def sample_bilinear_stack(images: np.ndarray, valid: np.ndarray, shapes: np.ndarray, frame: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sample_bilinear`` of many images at once: sample m of ``images`` [F, H, W] (each padded
    from its own size ``shapes`` [F, 2] (H, W)) in image ``frame`` [M] at ``uv`` [M, 2]; a
    non-finite ``uv`` gives NaN, not valid."""
    value, ok = np.empty(len(frame)), np.empty(len(frame), bool)
    _bilinear_kernel(images, valid, np.asarray(shapes, np.int64), np.asarray(frame, np.int64), np.asarray(uv, np.float64), value, ok)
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
    value = (1 - fx) * (1 - fy) * images[f, y0, x0] + fx * (1 - fy) * images[f, y0, x1] + (1 - fx) * fy * images[f, y1, x0] + fx * fy * images[f, y1, x1]
    return value, valid[f, y0, x0] and valid[f, y0, x1] and valid[f, y1, x0] and valid[f, y1, x1]


def fill_gaps(depth: np.ndarray) -> np.ndarray:
    """Nearest depth over each 3x3 neighbourhood of ``depth`` [H, W] (inf = empty).

    Points lifted from a neighbouring view land about one per pixel, leaving single-pixel
    gaps from rounding; filling them keeps those gaps from counting as newly observed.
    """
    return cv2.erode(depth.astype(np.float32), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE).astype(np.float64)
