"""Spherical SfM initialization (Ventura, ECCV 2016): own poses and points, device poses discarded.

LighthouseGS compares against it as the SfM that matches the capture motion best. Its
poses replace the device poses for every frame (``InitResult.viewmats``), so the
comparison measures it as a pose source as well as a point source.

Gauges, set from the device poses so that the result lives in the device world and
metric units: a sphere C_i = c + r d_i is fitted to the device poses (``fit_sphere``);
its radius r fixes the scale, its centre c the position, and the first training frame's
device rotation the orientation. The structure is built from the training frames; the
test frames (and training frames the pair graph misses) are registered against the
points afterwards, or, when they match too few points, chained from the nearest
registered frame through the device's relative rotation (counted in ``stats``).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lhgs.data.capture import Capture
from lhgs.errors import InitError
from lhgs.init.base import InitResult, PointCloud
from lhgs.init.sfm.features import FeatureConfig, MatchedFeatures, match_frames, normalized_keypoints, shared_intrinsics
from lhgs.init.sfm.sphere_camera import fit_sphere, sphere_viewmats
from lhgs.init.sfm.sphere_reconstruction import SphereReconstruction, SphereSolverConfig, reconstruct, register_frame
from lhgs.registry import register

NAME = "spherical_sfm"
# A sphere this small is a pure rotation (no parallax to triangulate with): round-off leaves
# the fitted radius at ~1e-16 m instead of 0, so zero itself is no test.
MIN_RADIUS_M = 1e-3


@register("init", NAME)
@dataclass
class SphericalSfmInit:
    features: FeatureConfig = field(default_factory=FeatureConfig)
    solver: SphereSolverConfig = field(default_factory=SphereSolverConfig)
    # Sphere radius in metres (the scale gauge); None fits it to the device poses.
    radius_m: float | None = None
    # Fewer points than this is a failure (InitError): too few to seed a Gaussian model.
    min_points: int = 100

    def validate(self) -> None:
        if self.radius_m is not None and self.radius_m <= 0:
            raise ValueError(f"radius_m = {self.radius_m}: must be positive")
        if self.min_points < 1:
            raise ValueError(f"min_points = {self.min_points}: must be >= 1")

    def run(self, capture: Capture) -> InitResult:
        start = time.perf_counter()
        train = capture.train_indices
        device = capture.viewmats()  # [N, 4, 4]
        centre, radius_fit, sphere_rms_m = fit_sphere(device[train])
        radius = self.radius_m if self.radius_m is not None else radius_fit
        check_radius(capture.root, radius, radius_fit)
        intr = shared_intrinsics(capture, list(range(len(capture))))
        focal_px = np.array([intr.fx, intr.fy])
        with tempfile.TemporaryDirectory(prefix="lhgs_sphere_") as tmp:
            matched = match_frames(capture, list(range(len(capture))), self.features, Path(tmp))
        xy = {f: normalized_keypoints(kp, intr) for f, kp in matched.keypoints.items()}
        recon = reconstruct(xy, matched.matches, train, len(capture), focal_px, radius, device[train[0], :3, :3],
                            self.solver)
        n_structure = 0 if recon is None else int(recon.registered.sum())
        if recon is None or n_structure < 3 or len(recon.points) < self.min_points:
            n_points = 0 if recon is None else len(recon.points)
            raise InitError(capture.root, NAME, f"{n_structure} frames and {n_points} points reconstructed "
                            f"(need 3 frames and min_points = {self.min_points}) from {matched.num_matches} "
                            "verified matches: too few features (textureless or non-overlapping capture)")
        rotations, by_resection, chained = _pose_all_frames(recon, xy, matched, device, focal_px, radius, self.solver)
        points = PointCloud(means=(recon.points + centre).astype(np.float32),
                            colors=_track_colors(capture, matched, recon),
                            frame_ids=_first_frames(recon))
        stats = {
            "num_points": len(points),
            "num_structure_frames": n_structure,
            "num_resected_frames": by_resection,
            "num_chained_frames": chained,
            "radius_m": float(radius),
            "device_sphere_rms_m": sphere_rms_m,
            "median_reprojection_error_px": float(np.median(recon.residual_px)),
            "time_s": time.perf_counter() - start,
        }
        return InitResult(points=points, viewmats=sphere_viewmats(rotations, radius, centre), stats=stats)


def _pose_all_frames(recon: SphereReconstruction, xy: dict[int, np.ndarray], matched: MatchedFeatures,
                     device: np.ndarray, focal_px: np.ndarray, radius_m: float,
                     cfg: SphereSolverConfig) -> tuple[np.ndarray, int, int]:
    """Rotations [N, 3, 3] for every frame, and how many were resected and chained."""
    rotations = recon.rotations.copy()
    posed = recon.registered.copy()
    unposed = np.flatnonzero(~posed)
    resected = {}
    for f in unposed:
        found = register_frame(recon, int(f), xy, matched.matches, focal_px, radius_m, cfg) if f in xy else None
        if found is not None:
            resected[int(f)] = found[0]
    for f, R in resected.items():
        rotations[f], posed[f] = R, True
    chain_from = np.flatnonzero(posed)
    for f in np.flatnonzero(~posed):
        # The nearest posed frame in capture order is the one the device drifted least from.
        k = chain_from[np.argmin(np.abs(chain_from - f))]
        rotations[f] = device[f, :3, :3] @ device[k, :3, :3].T @ rotations[k]
    return rotations, len(resected), int((~posed).sum())


def _track_colors(capture: Capture, matched: MatchedFeatures, recon: SphereReconstruction) -> np.ndarray:
    """[T, 3] sRGB colour of each point: the mean of its observations' pixels."""
    tracks = recon.tracks
    sums = np.zeros((tracks.num_tracks, 3))
    for f in np.unique(tracks.frame):
        sel = tracks.frame == f
        image = capture.image(int(f))  # [H, W, 3] sRGB in [0, 1]
        px = matched.keypoints[int(f)][tracks.keypoint[sel]]
        col = np.clip(px[:, 0].astype(int), 0, image.shape[1] - 1)
        row = np.clip(px[:, 1].astype(int), 0, image.shape[0] - 1)
        np.add.at(sums, tracks.track[sel], image[row, col])
    return (sums / np.bincount(tracks.track, minlength=tracks.num_tracks)[:, None]).astype(np.float32)


def _first_frames(recon: SphereReconstruction) -> np.ndarray:
    first = np.full(recon.tracks.num_tracks, np.iinfo(np.int32).max)
    np.minimum.at(first, recon.tracks.track, recon.tracks.frame)
    return first.astype(np.int32)


def check_radius(root: Path, radius: float, radius_fit: float) -> None:
    """Refuse a sphere too small to triangulate on (InitError naming the fitted radius)."""
    if not radius > MIN_RADIUS_M:
        raise InitError(root, NAME, f"device poses fit a sphere of radius {radius_fit:.3g} m (at most "
                        f"{MIN_RADIUS_M} m): a pure rotation, or cameras that do not look outward from a common centre")
