"""SIFT features and geometrically verified matches between capture frames, through pycolmap.

Both feature-based initializations start here: ``arkit_colmap`` hands the COLMAP
database on to COLMAP's triangulator, ``spherical_sfm`` reads the matches back as arrays.
Images are written (optionally upscaled) into a work folder named by frame index, so a
COLMAP image name always tells which capture frame it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import pycolmap

from lhgs.data.capture import TRANSFORMS, Capture, Intrinsics
from lhgs.errors import CaptureError

DATABASE = "database.db"
IMAGES = "images"


@dataclass
class FeatureConfig:
    # SIFT at 160x120 finds a few hundred keypoints per image; a 2x bicubic upscale gives
    # about 5x more triangulated points at the same accuracy (docs/decisions.md).
    upscale: float = 2.0
    # COLMAP's default cap; never reached at the capture sizes used here.
    max_num_features: int = 8192
    # Exhaustive matching: the lighthouse sweep closes a loop, which sequential matching
    # misses, and at <= 100 frames all pairs cost seconds.
    matcher: Literal["exhaustive", "sequential"] = "exhaustive"
    # Sequential matching only: neighbours matched on each side (COLMAP's default).
    sequential_overlap: int = 10
    # Lowe ratio test, COLMAP's default.
    max_ratio: float = 0.8
    # Pairs with fewer verified inliers are dropped (COLMAP's default).
    min_num_inliers: int = 15
    # RANSAC epipolar threshold in original-image pixels (COLMAP's 4 px at full size is
    # loose for 160 px images; 1.5 px keeps sub-pixel SIFT matches, rejects mismatches).
    max_error_px: float = 1.5

    def validate(self) -> None:
        if not 1.0 <= self.upscale <= 8.0:
            raise ValueError(f"upscale = {self.upscale}: must be in [1, 8]")
        if self.max_num_features < 1 or self.sequential_overlap < 1 or self.min_num_inliers < 5:
            raise ValueError("max_num_features, sequential_overlap must be >= 1 and min_num_inliers >= 5")
        if not 0.0 < self.max_ratio <= 1.0 or self.max_error_px <= 0.0:
            raise ValueError(f"max_ratio = {self.max_ratio} must be in (0, 1], max_error_px = {self.max_error_px} > 0")


@dataclass
class MatchedFeatures:
    """Keypoints and verified matches of a set of frames, in original-image pixels."""

    workdir: Path
    frame_of_image: dict[int, int]  # COLMAP image id -> capture frame index
    keypoints: dict[int, np.ndarray]  # frame index -> [M, 2] float64 pixels, (0.5, 0.5) = first pixel centre
    matches: dict[tuple[int, int], np.ndarray]  # (frame i < frame j) -> [K, 2] int keypoint indices
    camera: pycolmap.Camera  # the shared camera, in the (upscaled) pixels of the work images

    @property
    def database(self) -> Path:
        return self.workdir / DATABASE

    @property
    def image_dir(self) -> Path:
        return self.workdir / IMAGES

    @property
    def num_matches(self) -> int:
        return int(sum(len(m) for m in self.matches.values()))


def image_name(frame: int) -> str:
    return f"{frame:04d}.png"


def match_frames(capture: Capture, frames: list[int], cfg: FeatureConfig, workdir: Path) -> MatchedFeatures:
    """Extract SIFT on ``frames`` and match them; everything COLMAP writes stays in ``workdir``."""
    intr = shared_intrinsics(capture, frames)
    _write_images(capture, frames, cfg.upscale, workdir / IMAGES)
    pycolmap.logging.minloglevel = 2  # COLMAP logs every image at INFO; keep runs quiet
    camera = colmap_camera(intr, cfg.upscale)
    reader = pycolmap.ImageReaderOptions(camera_model=camera.model.name,
                                         camera_params=",".join(str(float(p)) for p in camera.params))
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = cfg.max_num_features
    # One thread: threaded extraction and matching write the database in finishing order, so the
    # matches (and the whole init) changed run to run under load.
    extraction.num_threads = 1
    db_path = workdir / DATABASE
    pycolmap.extract_features(db_path, workdir / IMAGES, image_names=[image_name(f) for f in frames],
                              camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader,
                              extraction_options=extraction, device=pycolmap.Device.cpu)
    matching = pycolmap.FeatureMatchingOptions()
    matching.sift.max_ratio = cfg.max_ratio
    matching.num_threads = 1
    verification = pycolmap.TwoViewGeometryOptions()
    verification.min_num_inliers = cfg.min_num_inliers
    verification.ransac.max_error = cfg.max_error_px * cfg.upscale
    # A fixed seed makes RANSAC, hence the whole init, repeatable run to run.
    verification.ransac.random_seed = 0
    if cfg.matcher == "exhaustive":
        pycolmap.match_exhaustive(db_path, matching_options=matching, verification_options=verification,
                                  device=pycolmap.Device.cpu)
    else:
        pairing = pycolmap.SequentialPairingOptions(overlap=cfg.sequential_overlap)
        pycolmap.match_sequential(db_path, matching_options=matching, pairing_options=pairing,
                                  verification_options=verification, device=pycolmap.Device.cpu)
    return _read_back(db_path, workdir, cfg.upscale)


def shared_intrinsics(capture: Capture, frames: list[int]) -> Intrinsics:
    """The intrinsics all ``frames`` share; per-frame intrinsics are not supported here."""
    first = capture.frames[frames[0]].intrinsics
    for f in frames:
        if capture.frames[f].intrinsics != first:
            raise CaptureError(capture.root / TRANSFORMS, f"frames[{f}] intrinsics", capture.frames[f].intrinsics,
                               "feature-based initializations need intrinsics shared by all frames")
    return first


def colmap_camera(intr: Intrinsics, upscale: float) -> pycolmap.Camera:
    """A COLMAP camera for images upscaled by ``upscale``. Both COLMAP and the capture put
    the first pixel centre at (0.5, 0.5), so pixel coordinates simply scale."""
    s = upscale
    pinhole = [intr.fx * s, intr.fy * s, intr.cx * s, intr.cy * s]
    model, params = (("PINHOLE", pinhole) if intr.camera_model == "PINHOLE"
                     else ("OPENCV", pinhole + list(intr.distortion)))
    return pycolmap.Camera(model=model, width=round(intr.width * s), height=round(intr.height * s), params=params)


def _write_images(capture: Capture, frames: list[int], upscale: float, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for f in frames:
        bgr = np.ascontiguousarray(capture.image(f)[..., ::-1])  # [H, W, 3] sRGB in [0, 1]
        if upscale != 1.0:
            intr = capture.frames[f].intrinsics
            size = (round(intr.width * upscale), round(intr.height * upscale))
            bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(folder / image_name(f)), np.clip(np.round(bgr * 255.0), 0, 255).astype(np.uint8))


def _read_back(db_path: Path, workdir: Path, upscale: float) -> MatchedFeatures:
    db = pycolmap.Database.open(db_path)
    try:
        frame_of_image = {im.image_id: int(Path(im.name).stem) for im in db.read_all_images()}
        keypoints = {frame_of_image[i]: db.read_keypoints(i)[:, :2].astype(np.float64) / upscale
                     for i in frame_of_image}
        matches = {}
        for pair_id, geometry in zip(*db.read_two_view_geometries()):
            inliers = np.asarray(geometry.inlier_matches, dtype=np.int64).reshape(-1, 2)
            if len(inliers) == 0:
                continue
            id1, id2 = pycolmap.pair_id_to_image_pair(pair_id)
            f1, f2 = frame_of_image[id1], frame_of_image[id2]
            matches[(f1, f2) if f1 < f2 else (f2, f1)] = inliers if f1 < f2 else inliers[:, ::-1]
        camera = db.read_all_cameras()[0]
    finally:
        db.close()
    return MatchedFeatures(workdir, frame_of_image, keypoints, matches, camera)


def normalized_keypoints(pixels: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels [M, 2] -> undistorted normalised image coordinates [M, 2] (x/z, y/z, OpenCV axes)."""
    if intr.camera_model == "PINHOLE":
        return (pixels - [intr.cx, intr.cy]) / [intr.fx, intr.fy]
    # K and the pixels share the capture's pixel-centre convention, so OpenCV's own
    # convention (first centre at 0, 0) cancels out.
    und = cv2.undistortPoints(pixels.reshape(-1, 1, 2).astype(np.float64), intr.K(), np.array(intr.distortion))
    return und.reshape(-1, 2)
