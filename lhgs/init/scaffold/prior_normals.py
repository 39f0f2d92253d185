"""A frame's normal prior as unit OpenCV camera vectors that face the camera, the form the plane
segmentation, fits and matches read."""

from __future__ import annotations

import numba
import numpy as np


def facing_unit_normals(normals_gl: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """[P, 3] unit normals in OpenCV camera axes from prior normals [P, 3] in OpenGL camera axes
    (any float dtype, not necessarily unit), flipped where they face away from their pixel's
    camera ray [P, 3] (OpenCV axes)."""
    out = np.empty((len(normals_gl), 3))
    _facing_kernel(np.ascontiguousarray(normals_gl), np.ascontiguousarray(rays, np.float64), out)
    return out


# Compiled: the numpy form (axis flip, norm, divide, dot, masked flip) made eight [P, 3]
# temporaries, 0.9 ms a frame at 160x120. The arithmetic is that form's, operation for
# operation, so the normals are the same bit for bit (tests/init/scaffold/test_init_prior_normals.py).
@numba.njit(cache=True)
def _facing_kernel(normals_gl, rays, out):
    """Writes ``out`` [P, 3] (float64) from ``normals_gl`` [P, 3] and ``rays`` [P, 3]."""
    for p in range(normals_gl.shape[0]):
        # OpenGL -> OpenCV: y and z change sign (a 180-degree turn about x).
        x, y, z = (np.float64(normals_gl[p, 0]) * 1.0, np.float64(normals_gl[p, 1]) * -1.0,
                   np.float64(normals_gl[p, 2]) * -1.0)
        norm = np.sqrt(x * x + y * y + z * z)
        norm = 1e-12 if norm < 1e-12 else norm  # a NaN norm stays NaN, as np.maximum keeps it
        x, y, z = x / norm, y / norm, z / norm
        if x * rays[p, 0] + y * rays[p, 1] + z * rays[p, 2] > 0:
            x, y, z = x * -1.0, y * -1.0, z * -1.0
        out[p, 0], out[p, 1], out[p, 2] = x, y, z
