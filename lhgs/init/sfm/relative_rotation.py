"""Relative rotation of two cameras on a common sphere, from point correspondences.

On the sphere (``sphere_camera``) the relative pose of cameras i and j is
x_j = R_ij x_i + r (R_ij e_z - e_z): the translation follows from the rotation, so the
essential matrix E(R_ij) = [R_ij e_z - e_z]_x R_ij has three degrees of freedom and the
unknown radius r drops out. Ventura solves it with a minimal 3-point solver; here the
rotation is instead refined from several starting guesses (see ``estimate``), which needs
no polynomial solver and is robust enough after COLMAP's geometric verification.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from lhgs.init.sfm.sphere_camera import E_Z

# Keeps the Sampson denominator positive when the optical axes coincide (E = 0).
_EPS = 1e-18
# Refine on the inliers, re-select them, refine again: the second round settles.
_REFINE_ROUNDS = 2
# Pure-rotation RANSAC: inlier threshold in pixels, wide enough for the parallax of a
# 25 cm-radius sweep at 1 m (about 10 px between frames 15 degrees apart at 160 px),
# and its number of 2-point samples (fixed seed: repeatable runs).
_PARALLAX_PX = 10.0
_KABSCH_SAMPLES = 200


def sampson_px(rotvec: np.ndarray, xy_i: np.ndarray, xy_j: np.ndarray, focal_px: float) -> np.ndarray:
    """Signed Sampson distances [K] (pixels) of normalised correspondences [K, 2] under E(R)."""
    R = Rotation.from_rotvec(rotvec).as_matrix()
    t = R @ E_Z - E_Z
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    E = tx @ R
    h_i = np.column_stack([xy_i, np.ones(len(xy_i))])
    h_j = np.column_stack([xy_j, np.ones(len(xy_j))])
    Ex_i = h_i @ E.T
    Etx_j = h_j @ E
    num = np.sum(h_j * Ex_i, axis=1)
    den = Ex_i[:, 0] ** 2 + Ex_i[:, 1] ** 2 + Etx_j[:, 0] ** 2 + Etx_j[:, 1] ** 2
    return focal_px * num / np.sqrt(den + _EPS)


def estimate(xy_i: np.ndarray, xy_j: np.ndarray, focal_px: float, threshold_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R_ij [3, 3] (camera i to camera j, OpenCV axes) and inlier mask [K] from
    normalised image coordinates [K, 2] of matched points.

    Matches that pass COLMAP's verification can still hold ~10% outliers on repeated
    texture (they lie along the near-horizontal epipolar lines of a yaw sweep), enough to
    pull a least-squares fit several degrees off. Hence starting guesses from two RANSACs:
    a pure-rotation one (2-point Kabsch samples, tolerant of parallax; exact as the
    baseline vanishes) and OpenCV's 5-point essential matrix (both of its rotations; good
    with large parallax). Each is refined under the spherical constraint with a
    redescending (Cauchy) loss, then on its inliers; the most inliers in front of both
    cameras wins. Ventura's minimal 3-point spherical solver is not implemented.
    """
    guesses = [_kabsch_ransac(xy_i, xy_j, _PARALLAX_PX / focal_px)]
    if len(xy_i) >= 5:
        E, _ = cv2.findEssentialMat(xy_i, xy_j, np.eye(3), method=cv2.RANSAC, prob=0.999,
                                    threshold=threshold_px / focal_px)
        if E is not None and E.shape == (3, 3):
            R1, R2, _ = cv2.decomposeEssentialMat(E)
            guesses += [R1, R2]
    best_R, best_inliers = np.eye(3), np.zeros(len(xy_i), dtype=bool)
    for R in guesses:
        rotvec = least_squares(sampson_px, Rotation.from_matrix(R).as_rotvec(), loss="cauchy", f_scale=threshold_px,
                               args=(xy_i, xy_j, focal_px)).x
        inliers = _consistent(rotvec, xy_i, xy_j, focal_px, threshold_px)
        for _ in range(_REFINE_ROUNDS):
            if inliers.sum() < 3:
                break
            rotvec = least_squares(sampson_px, rotvec, loss="soft_l1", f_scale=threshold_px,
                                   args=(xy_i[inliers], xy_j[inliers], focal_px)).x
            inliers = _consistent(rotvec, xy_i, xy_j, focal_px, threshold_px)
        if inliers.sum() > best_inliers.sum():
            best_R, best_inliers = Rotation.from_rotvec(rotvec).as_matrix(), inliers
    return best_R, best_inliers


def _consistent(rotvec: np.ndarray, xy_i: np.ndarray, xy_j: np.ndarray, focal_px: float,
                threshold_px: float) -> np.ndarray:
    """Mask [K] of correspondences within the Sampson threshold and in front of both
    cameras (two-view triangulation at unit radius: the radius only scales depths)."""
    R = Rotation.from_rotvec(rotvec).as_matrix()
    t = R @ E_Z - E_Z
    b_i = np.column_stack([xy_i, np.ones(len(xy_i))]) @ R.T  # R b_i
    b_j = np.column_stack([xy_j, np.ones(len(xy_j))])
    # depth_j b_j - depth_i R b_i = t in least squares, per correspondence (2x2 normal equations).
    A = np.stack([b_j, -b_i], axis=2)  # [K, 3, 2]
    AtA = np.swapaxes(A, 1, 2) @ A + 1e-12 * np.eye(2)
    depths = np.linalg.solve(AtA, (np.swapaxes(A, 1, 2) @ t)[..., None])[..., 0]  # [K, 2]
    front = (depths[:, 0] > 0) & (depths[:, 1] > 0)
    return front & (np.abs(sampson_px(rotvec, xy_i, xy_j, focal_px)) < threshold_px)


def _kabsch_ransac(xy_i: np.ndarray, xy_j: np.ndarray, threshold: float) -> np.ndarray:
    """Rotation [3, 3] mapping the bearings of xy_i onto those of xy_j with the most
    inliers (angular error below ``threshold`` radians), refitted on them."""
    b_i, b_j = _bearings(xy_i), _bearings(xy_j)
    if len(b_i) < 3:
        return _kabsch(b_i, b_j)
    samples = np.random.default_rng(0).integers(0, len(b_i), size=(_KABSCH_SAMPLES, 2))
    H = np.einsum("ski,skj->sij", b_j[samples], b_i[samples])  # [S, 3, 3] cross-covariance
    U, _, Vt = np.linalg.svd(H)
    D = np.ones((len(H), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U * D[:, None, :] @ Vt  # [S, 3, 3] proper rotations
    cos = np.einsum("kj,skj->sk", b_j, np.einsum("sij,kj->ski", R, b_i))
    inliers = cos > np.cos(threshold)
    best = inliers[np.argmax(inliers.sum(axis=1))]
    return _kabsch(b_i[best], b_j[best]) if best.sum() >= 3 else R[0]


def _kabsch(b_i: np.ndarray, b_j: np.ndarray) -> np.ndarray:
    """Rotation [3, 3] that best maps unit bearings b_i [K, 3] onto b_j [K, 3]."""
    rot, _ = Rotation.align_vectors(b_j, b_i)
    return rot.as_matrix()


def _bearings(xy: np.ndarray) -> np.ndarray:
    """Unit bearing vectors [K, 3] of normalised image coordinates [K, 2]."""
    b = np.column_stack([xy, np.ones(len(xy))])
    return b / np.linalg.norm(b, axis=1, keepdims=True)
