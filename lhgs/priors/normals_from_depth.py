"""Normals from a depth map, with no weights: each pixel's normal is that of the plane fitted
(least squares, the smallest principal axis) to the back-projected points of its window.

The window's sums (of 1, p and p p^T over valid pixels) come from box filters, so the whole map
costs a few image passes and one batched 3x3 eigen-solve. A window that straddles a depth edge
fits neither surface: pixels whose window's depths spread by more than ``max_relative_spread``
of their own depth get no normal (zeros, "no value" in the capture format). A depth map known
only up to scale gives the same normals; an unknown shift bends them.
"""

from __future__ import annotations

import cv2
import numpy as np

from lhgs.geometry.convention import backproject_zdepth, normals_gl_to_cv

# The fit's window (pixels, odd): 7 gives a stable plane at 160x120 while staying inside a wall.
WINDOW = 7
# The least fraction of valid pixels a window needs for a fit.
MIN_VALID = 0.5


def normals_from_depth(depth: np.ndarray, K: np.ndarray, window: int = WINDOW,
                       max_relative_spread: float = 0.1) -> np.ndarray:
    """Unit normals [H, W, 3], camera frame, OpenGL axes, facing the camera (the capture
    format's convention), of ``depth`` [H, W] (z-depth, 0 = no value) seen through the pinhole
    ``K`` [3, 3] (pixel centres at +0.5); zeros where no plane can be fitted."""
    if window < 3 or window % 2 == 0:
        raise ValueError(f"window = {window}: must be an odd number >= 3")
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    z = np.where(valid, depth, 0.0)
    h, w = z.shape
    points = backproject_zdepth(z, K)  # [H, W, 3] OpenCV

    def box(a: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(a, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)

    count = box(valid.astype(np.float64))
    mean = np.stack([box(points[..., i]) for i in range(3)], axis=-1) / np.maximum(count, 1)[..., None]
    second = np.empty((h, w, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            second[..., i, j] = second[..., j, i] = box(points[..., i] * points[..., j])
    cov = second / np.maximum(count, 1)[..., None, None] - mean[..., :, None] * mean[..., None, :]
    _, vectors = np.linalg.eigh(cov)
    normal = vectors[..., :, 0]  # the smallest axis
    normal *= np.where((normal * points).sum(-1) > 0, -1.0, 1.0)[..., None]  # towards the camera
    z_mean = mean[..., 2]
    z_spread = np.sqrt(np.maximum(box(z * z) / np.maximum(count, 1) - z_mean**2, 0.0))
    ok = valid & (count >= MIN_VALID * window * window) & (z_spread <= max_relative_spread * np.maximum(z, 1e-12))
    return np.where(ok[..., None], normals_gl_to_cv(normal), 0.0).astype(np.float32)
