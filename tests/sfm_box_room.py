"""A textured box room ray-cast analytically, for the feature-based initialization tests.

The cameras sweep like a lighthouse: their centres lie exactly on a sphere around a
fixed motion centre, optical axis outward, so the same capture checks ARKit+COLMAP
triangulation (points must land on the walls) and spherical SfM (rotations must be
recovered). Distances to the true surface are closed-form: the walls are the box faces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import skimage.data
from scipy.spatial.transform import Rotation

from lhgs.data.capture import Intrinsics
from lhgs.data.writer import FrameRecord, write_capture
from lhgs.geometry.convention import backproject_zdepth, c2w_gl_to_viewmat, invert_rigid

# Half-extents (metres) of the room and the motion centre inside it: off-centre, so the
# walls are at different distances (1.1 m to 2.0 m) as in a real room.
HALF_EXTENTS_M = np.array([1.6, 1.2, 1.9])
MOTION_CENTRE_M = np.array([0.25, -0.1, -0.3])
# 3x3 supersampling per pixel: anti-aliasing, so SIFT sees a clean image.
SUPERSAMPLE = 3
# Two textures per axis pair (the two opposite faces), all bundled with scikit-image.
_TEXTURES = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field")


def sphere_c2w_gl(n_frames: int, radius_m: float, pitch_amp_deg: float = 10.0) -> np.ndarray:
    """[N, 4, 4] OpenGL camera-to-world poses on a sphere around MOTION_CENTRE_M, looking
    outward: a full yaw turn with a sinusoidal pitch, so the rotations span 3 DoF."""
    yaw = np.linspace(0.0, 360.0, n_frames, endpoint=False)
    pitch = pitch_amp_deg * np.sin(np.radians(2.0 * yaw))
    rot = Rotation.from_euler("YX", np.stack([yaw, pitch], axis=1), degrees=True).as_matrix()
    forward = -rot[:, :, 2]  # OpenGL cameras look down -z
    c2w = np.tile(np.eye(4), (n_frames, 1, 1))
    c2w[:, :3, :3] = rot
    c2w[:, :3, 3] = MOTION_CENTRE_M + radius_m * forward
    return c2w


def render(c2w_gl: np.ndarray, K: np.ndarray, width: int, height: int, textured: bool) -> tuple[np.ndarray, np.ndarray]:
    """Image [H, W, 3] uint8 sRGB and z-depth [H, W] metres of the room from one pose."""
    s = SUPERSAMPLE
    K_fine = np.diag([s, s, 1.0]) @ K
    rays_cam = backproject_zdepth(np.ones((height * s, width * s)), K_fine)  # [h, w, 3] OpenCV, z = 1
    viewmat = c2w_gl_to_viewmat(c2w_gl)
    c2w_cv = invert_rigid(viewmat)
    dirs = rays_cam @ c2w_cv[:3, :3].T
    origin = c2w_cv[:3, 3]
    hit_t, axis = _hit_box(origin, dirs)
    points = origin + hit_t[..., None] * dirs
    colors = _shade(points, axis, dirs, textured)
    image = colors.reshape(height, s, width, s, 3).mean(axis=(1, 3))
    depth = hit_t.reshape(height, s, width, s).mean(axis=(1, 3))  # z = t because rays have z = 1
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8), depth.astype(np.float32)


def distance_to_walls_m(points: np.ndarray) -> np.ndarray:
    """[N] distance (metres) from world points [N, 3] to the nearest wall of the room."""
    # The box is centred on the world origin; exact for points inside or beside a face.
    return np.abs(np.abs(np.asarray(points)) - HALF_EXTENTS_M).min(axis=1)


def write_box_room(root: Path, n_frames: int = 24, radius_m: float = 0.25, textured: bool = True,
                   width: int = 160, height: int = 120, focal_px: float = 140.0) -> Path:
    """Write the capture (device poses = true poses, with GT depth) and return its folder."""
    intr = Intrinsics(width, height, focal_px, focal_px, width / 2.0, height / 2.0)
    frames = []
    for c2w in sphere_c2w_gl(n_frames, radius_m):
        image, depth = render(c2w, intr.K(), width, height, textured)
        frames.append(FrameRecord(image=image, c2w_gl=c2w, gt_c2w_gl=c2w, maps={"depth_file_path": depth}))
    write_capture(root, intr, frames, {"generator": "tests.sfm_box_room", "radius_m": radius_m})
    return Path(root)


def _hit_box(origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter [h, w] of the exit point from the box (origin inside) and the axis of
    the face it exits through [h, w]."""
    with np.errstate(divide="ignore"):
        bound = np.where(dirs > 0, HALF_EXTENTS_M, -HALF_EXTENTS_M)
        t_axis = np.where(dirs != 0, (bound - origin) / dirs, np.inf)
    axis = np.argmin(t_axis, axis=-1)
    return np.take_along_axis(t_axis, axis[..., None], axis=-1)[..., 0], axis


def _shade(points: np.ndarray, axis: np.ndarray, dirs: np.ndarray, textured: bool) -> np.ndarray:
    """sRGB colours [h, w, 3] in [0, 1] of wall points [h, w, 3]."""
    if not textured:
        return np.full(points.shape, 0.7)
    out = np.zeros(points.shape)
    for ax in range(3):
        u_ax, v_ax = [a for a in range(3) if a != ax]
        for side, positive in enumerate((False, True)):
            mask = (axis == ax) & ((dirs[..., ax] > 0) == positive)
            # Each texture is stretched over its whole face, never tiled: a repeated
            # pattern would make matches ambiguous, which is not what these tests test.
            tex = _texture(2 * ax + side)
            th, tw = tex.shape[:2]
            u = (points[mask, u_ax] / HALF_EXTENTS_M[u_ax] + 1.0) / 2.0
            v = (points[mask, v_ax] / HALF_EXTENTS_M[v_ax] + 1.0) / 2.0
            out[mask] = tex[np.clip((v * th).astype(int), 0, th - 1), np.clip((u * tw).astype(int), 0, tw - 1)]
    return out


_TEXTURE_CACHE: dict[int, np.ndarray] = {}


def _texture(face: int) -> np.ndarray:
    if face not in _TEXTURE_CACHE:
        _TEXTURE_CACHE[face] = getattr(skimage.data, _TEXTURES[face])()[..., :3].astype(np.float64) / 255.0
    return _TEXTURE_CACHE[face]
