"""The one place that converts between the capture's and the renderer's camera conventions.

Captures (nerfstudio / NeRFCapture / ARKit) store **camera-to-world** matrices with
**OpenGL** camera axes: x right, y up, the camera looks down -z. The renderer (as gsplat)
takes **world-to-camera** matrices ("viewmats") with **OpenCV** axes: x right, y down,
the camera looks down +z. Both are in metres. The two camera frames differ by a rotation
of 180 degrees about x, i.e. ``diag(1, -1, -1)``.
"""

from __future__ import annotations

import numpy as np

# Maps OpenGL camera coordinates to OpenCV camera coordinates (and back: it is its own inverse).
GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def c2w_gl_to_viewmat(c2w_gl: np.ndarray) -> np.ndarray:
    """OpenGL camera-to-world [..., 4, 4] -> OpenCV world-to-camera [..., 4, 4]."""
    c2w_cv = np.array(c2w_gl, dtype=np.float64, copy=True)
    c2w_cv[..., :3, :3] = c2w_cv[..., :3, :3] @ GL_TO_CV
    return invert_rigid(c2w_cv)


def viewmat_to_c2w_gl(viewmat: np.ndarray) -> np.ndarray:
    """OpenCV world-to-camera [..., 4, 4] -> OpenGL camera-to-world [..., 4, 4]."""
    c2w = invert_rigid(np.asarray(viewmat, dtype=np.float64))
    c2w[..., :3, :3] = c2w[..., :3, :3] @ GL_TO_CV
    return c2w


def normals_gl_to_cv(normals: np.ndarray) -> np.ndarray:
    """Camera-frame vectors [..., 3] from OpenGL axes to OpenCV axes (also the inverse)."""
    return normals * np.array([1.0, -1.0, -1.0], dtype=normals.dtype)


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms [..., 4, 4] without a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ t[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def rigidity_error(T: np.ndarray) -> float:
    """How far a 4x4 matrix is from a rigid transform: max of |R^T R - I|, |det R - 1|
    and the bottom row's deviation from (0, 0, 0, 1)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    ortho = np.abs(R.T @ R - np.eye(3)).max()
    det = abs(np.linalg.det(R) - 1.0)
    bottom = np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max()
    return float(max(ortho, det, bottom))


def backproject_zdepth(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Z-depth map [H, W] (metres) and OpenCV intrinsics [3, 3] -> camera-frame (OpenCV)
    points [H, W, 3], sampled at pixel centres (u + 0.5, v + 0.5)."""
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    return np.stack([x, y, depth], axis=-1)
