"""ARKit+COLMAP initialization: SIFT matches triangulated with the device poses held fixed.

This is the usual way to initialise 3DGS on a phone capture when COLMAP's own SfM fails
on the small baseline: keep ARKit's poses and let COLMAP only triangulate. Drifting
device poses therefore show up directly as point error, which is what the comparison
with LighthouseGS's plane scaffold measures.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pycolmap

from lhgs.data.capture import Capture
from lhgs.errors import InitError
from lhgs.init.base import InitResult, PointCloud
from lhgs.init.sfm.features import FeatureConfig, MatchedFeatures, image_name, match_frames
from lhgs.registry import register

NAME = "arkit_colmap"


@register("init", NAME)
@dataclass
class ArkitColmapInit:
    features: FeatureConfig = field(default_factory=FeatureConfig)
    # Rays closer than this (degrees) give depth too uncertain to keep. COLMAP uses 1.5;
    # at a 20-30 cm baseline and 2 m depth that admits ~8 cm depth error per pixel.
    min_tri_angle_deg: float = 1.5
    # Reprojection error (original-image pixels) above which an observation is dropped;
    # COLMAP's 4 px is meant for megapixel images, 2 px is the same angle at 160 px.
    max_reproj_error_px: float = 2.0
    # Fewer triangulated points than this is a failure (InitError), not a tiny cloud:
    # a few dozen points cannot seed a Gaussian model of a room.
    min_points: int = 100

    def validate(self) -> None:
        if self.min_tri_angle_deg < 0.0 or self.max_reproj_error_px <= 0.0 or self.min_points < 1:
            raise ValueError("min_tri_angle_deg >= 0, max_reproj_error_px > 0 and min_points >= 1 are required")

    def run(self, capture: Capture) -> InitResult:
        start = time.perf_counter()
        frames = capture.train_indices
        with tempfile.TemporaryDirectory(prefix="lhgs_colmap_") as tmp:
            matched = match_frames(capture, frames, self.features, Path(tmp))
            if matched.num_matches == 0:
                raise InitError(capture.root, NAME, f"no verified feature matches between the {len(frames)} "
                                "training frames (textureless or non-overlapping capture)")
            rec = self._triangulate(capture, matched)
        points = _point_cloud(rec, matched.frame_of_image)
        if len(points) < self.min_points:
            raise InitError(capture.root, NAME, f"only {len(points)} points triangulated (min_points = "
                            f"{self.min_points}) from {matched.num_matches} matches")
        stats = {
            "num_points": len(points),
            "num_verified_pairs": len(matched.matches),
            "num_matches": matched.num_matches,
            "mean_track_length": float(rec.compute_mean_track_length()),
            "mean_reprojection_error_px": float(rec.compute_mean_reprojection_error()) / self.features.upscale,
            "time_s": time.perf_counter() - start,
        }
        return InitResult(points=points, stats=stats)

    def _triangulate(self, capture: Capture, matched: MatchedFeatures) -> pycolmap.Reconstruction:
        """COLMAP's point triangulator on a reconstruction whose poses are the device poses."""
        rec = pycolmap.Reconstruction()
        rec.add_camera_with_trivial_rig(matched.camera)
        for image_id, frame in matched.frame_of_image.items():
            image = pycolmap.Image(name=image_name(frame), camera_id=matched.camera.camera_id, image_id=image_id)
            cam_from_world = pycolmap.Rigid3d(capture.frames[frame].viewmat[:3, :4])  # OpenCV world-to-camera
            rec.add_image_with_trivial_frame(image, cam_from_world)
        options = pycolmap.IncrementalPipelineOptions()
        error_px = self.max_reproj_error_px * self.features.upscale
        options.mapper.filter_max_reproj_error = error_px
        options.mapper.filter_min_tri_angle = self.min_tri_angle_deg
        options.triangulation.min_angle = self.min_tri_angle_deg
        options.triangulation.merge_max_reproj_error = error_px
        options.triangulation.complete_max_reproj_error = error_px
        options.random_seed = 0  # repeatable runs
        options.num_threads = 1  # and the same bundle adjustment sums at any core count
        out = matched.workdir / "sparse"
        out.mkdir()
        return pycolmap.triangulate_points(rec, matched.database, matched.image_dir, out,
                                           options=options, refine_intrinsics=False)


def _point_cloud(rec: pycolmap.Reconstruction, frame_of_image: dict[int, int]) -> PointCloud:
    """Points with their colours (COLMAP's average over the track's pixels); each point's
    frame is the earliest frame of its track."""
    pts = list(rec.points3D.values())
    means = np.array([p.xyz for p in pts], dtype=np.float32).reshape(-1, 3)
    colors = np.array([p.color for p in pts], dtype=np.float32).reshape(-1, 3) / 255.0
    frame_ids = np.array([min(frame_of_image[el.image_id] for el in p.track.elements) for p in pts], dtype=np.int32)
    return PointCloud(means=means, colors=colors, frame_ids=frame_ids)
