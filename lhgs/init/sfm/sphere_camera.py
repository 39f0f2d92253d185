"""The spherical camera model of Ventura's "Structure from Motion on a Sphere" (ECCV 2016).

Every camera sits on a sphere of radius r around a motion centre c, its optical axis
pointing outward along the radius, so a pose is a rotation alone. With OpenCV
world-to-camera rotation R (x_cam = R x_world + t), the optical axis in the world is
d = R^T e_z, the centre is C = c + r d, hence

    t = -R C = -R c - r R R^T e_z = -R c - r e_z.

In the sphere's own frame (c = 0) the translation is the same (0, 0, -r) for every camera.
"""

from __future__ import annotations

import numpy as np

E_Z = np.array([0.0, 0.0, 1.0])


def sphere_viewmats(rotations: np.ndarray, radius_m: float, centre_m: np.ndarray) -> np.ndarray:
    """OpenCV world-to-camera rotations [N, 3, 3] -> viewmats [N, 4, 4] on the sphere."""
    n = len(rotations)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = rotations
    out[:, :3, 3] = -rotations @ np.asarray(centre_m, dtype=np.float64) - radius_m * E_Z
    return out


def fit_sphere(viewmats: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere through poses [N, 4, 4] under the model C_i = c + r d_i.

    Returns the centre [3] (metres), the radius (metres) and the RMS residual (metres) of
    the camera centres. Linear in (c, r): 3N equations, 4 unknowns; well posed as soon as
    the optical axes are not all parallel.
    """
    R, t = viewmats[:, :3, :3], viewmats[:, :3, 3]
    centres = -np.einsum("nji,nj->ni", R, t)  # C = -R^T t
    axes = R[:, 2, :]  # d = R^T e_z is the third row of R
    A = np.zeros((3 * len(R), 4))
    A[:, :3] = np.tile(np.eye(3), (len(R), 1))
    A[:, 3] = axes.reshape(-1)
    sol, *_ = np.linalg.lstsq(A, centres.reshape(-1), rcond=None)
    rms = float(np.sqrt(np.mean(np.sum((centres - sol[:3] - sol[3] * axes) ** 2, axis=1))))
    return sol[:3], float(sol[3]), rms


def to_camera(rotations: np.ndarray, points: np.ndarray, radius_m: float) -> np.ndarray:
    """Camera-frame points [M, 3] (OpenCV, metres) of points [M, 3] (sphere frame) seen by
    cameras with rotations [M, 3, 3] (one camera per point)."""
    return np.einsum("mij,mj->mi", rotations, points) - radius_m * E_Z


def project(rotations: np.ndarray, points: np.ndarray, radius_m: float, K: np.ndarray) -> np.ndarray:
    """Pixels [M, 2] of points [M, 3] (sphere frame) seen by cameras with rotations
    [M, 3, 3]; the first pixel centre is (0.5, 0.5) when K follows the capture's convention."""
    cam = to_camera(rotations, points, radius_m)
    return cam[:, :2] / cam[:, 2:3] * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]


def centres(rotations: np.ndarray, radius_m: float) -> np.ndarray:
    """Camera centres [N, 3] in the sphere frame (c = 0) for rotations [N, 3, 3]."""
    return radius_m * rotations[:, 2, :]
