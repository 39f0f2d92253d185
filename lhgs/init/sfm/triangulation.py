"""Linear multi-view triangulation of tracks from world-space rays."""

from __future__ import annotations

import numpy as np


def triangulate_rays(origins: np.ndarray, dirs: np.ndarray, track: np.ndarray,
                     num_tracks: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares intersection of each track's rays, and its triangulation angle.

    origins [M, 3] metres and unit dirs [M, 3] of the observation rays, track [M] ids.
    Returns points [T, 3] (the point nearest, in squared distance, to all its rays) and
    the widest angle between two rays of the track [T] in degrees (from the ray most
    off the mean direction to every other ray: exact for two rays, a tight bound beyond).
    """
    proj = np.eye(3) - dirs[:, :, None] * dirs[:, None, :]  # [M, 3, 3] projector orthogonal to the ray
    A = np.zeros((num_tracks, 3, 3))
    b = np.zeros((num_tracks, 3))
    np.add.at(A, track, proj)
    np.add.at(b, track, np.einsum("mij,mj->mi", proj, origins))
    # pinv, not solve: parallel rays give a singular system, which the angle test rejects.
    points = np.einsum("tij,tj->ti", np.linalg.pinv(A), b)
    return points, _max_angle_deg(dirs, track, num_tracks)


def _max_angle_deg(dirs: np.ndarray, track: np.ndarray, num_tracks: int) -> np.ndarray:
    mean = np.zeros((num_tracks, 3))
    np.add.at(mean, track, dirs)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
    off_mean = np.einsum("mi,mi->m", dirs, mean[track])
    # The most off-mean ray of each track: the smallest cosine to the mean.
    order = np.lexsort((off_mean, track))
    first = np.flatnonzero(np.r_[True, track[order][1:] != track[order][:-1]])
    extreme = np.zeros((num_tracks, 3))
    extreme[track[order][first]] = dirs[order][first]
    cos = np.clip(np.einsum("mi,mi->m", dirs, extreme[track]), -1.0, 1.0)
    min_cos = np.ones(num_tracks)
    np.minimum.at(min_cos, track, cos)
    return np.degrees(np.arccos(min_cos))
