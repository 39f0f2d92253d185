"""Bundle adjustment of rotations and points for cameras on a sphere of fixed radius.

The radius is held fixed because it sets the scale gauge: scaling the points and the
radius together leaves every reprojection unchanged. One rotation is held fixed too (the
rotation gauge). Points are plain 3D positions in the sphere frame; Ventura's
inverse-depth parameterisation is not needed at room scale, where every point is a few
metres away and triangulated from rays at least a degree apart.

The solver is Levenberg-Marquardt on the reduced camera system (the points eliminated by
their Schur complement), with analytic Jacobians and a Huber loss by reweighting.
scipy's sparse ``least_squares`` was tried first: its inexact (LSMR) steps on this
ill-conditioned problem (depth and rotation nearly trade off at a 25 cm radius) were
still far from the optimum after 500 evaluations, where this converges in a few dozen
iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from lhgs.init.huber import huber_cost, huber_weights
from lhgs.init.sfm.sphere_camera import E_Z, project

# LM damping: start, bounds and the factor it changes by after a rejected/accepted step.
_LAMBDA_START, _LAMBDA_MIN, _LAMBDA_MAX, _LAMBDA_FACTOR = 1e-3, 1e-9, 1e9, 10.0
# Stop when a step lowers the cost by less than this fraction.
_REL_TOL = 1e-9


@dataclass
class Observations:
    """Each observation m is point ``track[m]`` seen by camera ``camera[m]`` at ``px[m]``."""

    camera: np.ndarray  # [M] int64 index into the rotations being adjusted
    track: np.ndarray  # [M] int64 index into the points
    px: np.ndarray  # [M, 2] pixel coordinates under the camera matrix passed alongside


def reprojection_px(rotations: np.ndarray, points: np.ndarray, obs: Observations, radius_m: float,
                    K: np.ndarray) -> np.ndarray:
    """Residuals [M, 2] (pixels) of the observations under rotations [F, 3, 3] and points [T, 3]."""
    return project(rotations[obs.camera], points[obs.track], radius_m, K) - obs.px


def bundle_adjust(rotations: np.ndarray, points: np.ndarray, obs: Observations, radius_m: float, K: np.ndarray,
                  fixed_camera: int, loss_scale_px: float, max_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Refined rotations [F, 3, 3] and points [T, 3] minimising the Huber cost (scale
    ``loss_scale_px``) of the reprojection errors; camera ``fixed_camera`` stays fixed."""
    R = np.array(rotations, dtype=np.float64)
    X = np.array(points, dtype=np.float64)
    cost = huber_cost(np.linalg.norm(reprojection_px(R, X, obs, radius_m, K), axis=1), loss_scale_px)
    lam = _LAMBDA_START
    for _ in range(max_iterations):
        d_rot, d_pts = _lm_step(R, X, obs, radius_m, K, fixed_camera, loss_scale_px, lam)
        R_new = Rotation.from_rotvec(d_rot).as_matrix() @ R  # left perturbation, as in the Jacobian
        X_new = X + d_pts
        new_cost = huber_cost(np.linalg.norm(reprojection_px(R_new, X_new, obs, radius_m, K), axis=1), loss_scale_px)
        if new_cost < cost:
            done = cost - new_cost < _REL_TOL * cost
            R, X, cost, lam = R_new, X_new, new_cost, max(lam / _LAMBDA_FACTOR, _LAMBDA_MIN)
            if done:
                break
        else:
            lam *= _LAMBDA_FACTOR
            if lam > _LAMBDA_MAX:
                break
    return R, X


def _lm_step(R: np.ndarray, X: np.ndarray, obs: Observations, radius_m: float, K: np.ndarray, fixed: int,
             k: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """One damped Gauss-Newton step: rotation updates [F, 3] (left, axis-angle) and point updates [T, 3]."""
    n_cam, n_pts = len(R), len(X)
    Rm = R[obs.camera]
    q = np.einsum("mij,mj->mi", Rm, X[obs.track])  # rotated point, before the radius offset
    p = q - radius_m * E_Z
    z = p[:, 2]
    fx, fy = K[0, 0], K[1, 1]
    res = p[:, :2] / z[:, None] * [fx, fy] + K[:2, 2] - obs.px
    d_proj = np.zeros((len(z), 2, 3))  # d pixel / d camera point
    d_proj[:, 0, 0], d_proj[:, 0, 2] = fx / z, -fx * p[:, 0] / z**2
    d_proj[:, 1, 1], d_proj[:, 1, 2] = fy / z, -fy * p[:, 1] / z**2
    J_c = -d_proj @ _skew(q)  # d(exp(d) R X) / d d = -[R X]_x
    J_p = d_proj @ Rm
    s = np.linalg.norm(res, axis=1)
    w = huber_weights(s, k)[:, None, None]
    J_cT, J_pT = np.swapaxes(J_c, 1, 2) * w, np.swapaxes(J_p, 1, 2) * w
    U = np.zeros((n_cam, 3, 3))
    V = np.zeros((n_pts, 3, 3))
    g_c = np.zeros((n_cam, 3))
    g_p = np.zeros((n_pts, 3))
    np.add.at(U, obs.camera, J_cT @ J_c)
    np.add.at(V, obs.track, J_pT @ J_p)
    np.add.at(g_c, obs.camera, np.einsum("mij,mj->mi", J_cT, res))
    np.add.at(g_p, obs.track, np.einsum("mij,mj->mi", J_pT, res))
    W = J_cT @ J_p  # [M, 3, 3] camera-point coupling of each observation
    U += lam * np.eye(3) * np.einsum("nii->ni", U)[:, :, None] + 1e-12 * np.eye(3)
    V += lam * np.eye(3) * np.einsum("nii->ni", V)[:, :, None] + 1e-12 * np.eye(3)
    V_inv = np.linalg.inv(V)
    Y = W @ V_inv[obs.track]  # [M, 3, 3]
    m_a, m_b = _same_track_pairs(obs.track)
    S = np.zeros((n_cam, n_cam, 3, 3))
    S[np.arange(n_cam), np.arange(n_cam)] += U
    np.add.at(S, (obs.camera[m_a], obs.camera[m_b]), -Y[m_a] @ np.swapaxes(W[m_b], 1, 2))
    rhs = -g_c
    np.add.at(rhs, obs.camera, np.einsum("mij,mj->mi", Y, g_p[obs.track]))
    free = np.delete(np.arange(n_cam), fixed)
    S_free = S[np.ix_(free, free)].transpose(0, 2, 1, 3).reshape(3 * len(free), 3 * len(free))
    d_rot = np.zeros((n_cam, 3))
    d_rot[free] = np.linalg.solve(S_free, rhs[free].ravel()).reshape(-1, 3)
    WT_d = np.zeros((n_pts, 3))
    np.add.at(WT_d, obs.track, np.einsum("mji,mj->mi", W, d_rot[obs.camera]))
    d_pts = np.einsum("tij,tj->ti", V_inv, -g_p - WT_d)
    return d_rot, d_pts


def _same_track_pairs(track: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (a, b) [P] of observation indices that see the same point."""
    order = np.argsort(track, kind="stable")
    counts = np.bincount(track)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    length = counts[track[order]]
    a = np.repeat(order, length)
    within = np.arange(len(a)) - np.repeat(np.cumsum(length) - length, length)
    b = order[np.repeat(starts[track[order]], length) + within]
    return a, b


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices [M, 3, 3] of vectors [M, 3]."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out
