"""Quality of an initialization on a capture with ground truth (synthetic scenes).

- accuracy: distance (metres) of each point to the true surface, median and 90th percentile;
- completeness: share of true surface pixels of the training views within 2 cm and 5 cm of a point;
- count and time; and, for inits that estimate their own poses, rotation and translation errors.

Points live in the frame of the poses they were built with: device poses (drifting) or an
init's own. They are carried into the true frame before scoring: a point that records the
frame that added it goes through that frame's device-to-true correction (so pose drift that
the init did not cause is not held against it); any other point goes through the similarity
that best aligns the init's cameras to the true ones. A point is scored in the training view
(true pose) that sees it nearest its image centre, as its distance to the true surface's
tangent plane at the pixel it falls in (true normals), or its depth error without them.

The plane scaffold's scale is that of the first frame's prior, which is relative (one unknown
factor); ``depth_gauge`` additionally reports accuracy and completeness after fixing that one
gauge: every point's depth in its own (device) camera multiplied by one global factor, the
median ratio of true to estimated depth (closed form, robust), as monocular reconstructions are
scored up to scale. A shift is no gauge: a wrong one bends planes, which the metric must see.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from lhgs.data.capture import Capture, Intrinsics
from lhgs.geometry.convention import backproject_zdepth, invert_rigid, normals_gl_to_cv
from lhgs.init.base import InitResult

# Radii of the completeness figures, metres.
COMPLETENESS_RADII_M = (0.02, 0.05)
# Pixel stride of the true surface samples for completeness: every second row and column
# (a quarter of the pixels) changes the figure by well under a per cent and quarters the cost.
COMPLETENESS_STRIDE = 2


@dataclass
class InitQuality:
    points: int
    time_s: float | None
    scored_points: int  # points that some training view sees on valid true depth
    accuracy_median_m: float
    accuracy_p90_m: float
    completeness_2cm: float
    completeness_5cm: float
    accuracy_gauge_median_m: float | None = None  # after the global depth-scale gauge fit
    accuracy_gauge_p90_m: float | None = None
    completeness_gauge_2cm: float | None = None
    completeness_gauge_5cm: float | None = None
    gauge_scale: float | None = None
    rotation_error_median_deg: float | None = None  # own poses only, after similarity alignment
    rotation_error_max_deg: float | None = None
    translation_error_rmse_m: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def has_ground_truth(capture: Capture) -> bool:
    return capture.has_gt_poses and capture.has("depth_file_path")


def init_quality(capture: Capture, result: InitResult, time_s: float | None = None,
                 depth_gauge: bool = True) -> InitQuality:
    """Score ``result`` against the capture's true depth and poses (``has_ground_truth``)."""
    indices = capture.train_indices
    cloud = result.points
    est_c2w = None if result.viewmats is None else invert_rigid(result.viewmats)
    points = true_frame_points(capture, cloud.means.astype(np.float64), cloud.frame_ids, est_c2w)
    errors = surface_errors(capture, points, indices)
    scored = errors[np.isfinite(errors)]
    complete = completeness(capture, points, indices)
    quality = InitQuality(
        points=len(cloud),
        time_s=time_s if time_s is not None else result.stats.get("time_s"),
        scored_points=int(scored.size),
        accuracy_median_m=_percentile(scored, 50),
        accuracy_p90_m=_percentile(scored, 90),
        completeness_2cm=complete[0],
        completeness_5cm=complete[1],
    )
    if depth_gauge and cloud.frame_ids is not None and est_c2w is None:
        gauged, scale = gauge_corrected_points(capture, cloud.means.astype(np.float64), cloud.frame_ids)
        gauge_errors = surface_errors(capture, gauged, indices)
        gauge_errors = gauge_errors[np.isfinite(gauge_errors)]
        quality.accuracy_gauge_median_m = _percentile(gauge_errors, 50)
        quality.accuracy_gauge_p90_m = _percentile(gauge_errors, 90)
        quality.completeness_gauge_2cm, quality.completeness_gauge_5cm = completeness(capture, gauged, indices)
        quality.gauge_scale = scale
    if est_c2w is not None:
        rot_err, trans_rmse = pose_errors(est_c2w, invert_rigid(capture.viewmats(gt=True)))
        quality.rotation_error_median_deg = float(np.median(rot_err))
        quality.rotation_error_max_deg = float(rot_err.max())
        quality.translation_error_rmse_m = trans_rmse
    return quality


def true_frame_points(capture: Capture, means: np.ndarray, frame_ids: np.ndarray | None,
                      est_c2w: np.ndarray | None) -> np.ndarray:
    """[N, 3] points ``means`` [N, 3] carried into the true world frame (see the module docstring).

    est_c2w [F, 4, 4]: the init's own OpenCV camera-to-world poses, or None (device poses)."""
    true_c2w = invert_rigid(capture.viewmats(gt=True))
    if est_c2w is None and frame_ids is not None:
        correction = true_c2w @ capture.viewmats()  # [F, 4, 4] device world -> true world, per frame
        T = correction[frame_ids]
        return (T[:, :3, :3] @ means[:, :, None])[:, :, 0] + T[:, :3, 3]
    source = invert_rigid(capture.viewmats()) if est_c2w is None else est_c2w
    scale, rot, trans = align_similarity(source, true_c2w)
    return scale * means @ rot.T + trans


def gauge_corrected_points(capture: Capture, means: np.ndarray, frame_ids: np.ndarray) -> tuple[np.ndarray, float]:
    """Points [N, 3] in the true frame after one global depth scale, applied in each point's own
    (device) camera: the median ratio of the true depth where the points fall to their own."""
    viewmats = capture.viewmats()
    cam = np.einsum("nij,nj->ni", viewmats[frame_ids, :3, :3], means) + viewmats[frame_ids, :3, 3]
    true_z = np.full(len(means), np.nan)
    for f in np.unique(frame_ids):
        sel = np.flatnonzero(frame_ids == f)
        true_z[sel] = _depth_at(capture, int(f), cam[sel])
    ok = np.isfinite(true_z) & (cam[:, 2] > 0)
    scale = float(np.median(true_z[ok] / cam[ok, 2])) if ok.any() else 1.0
    true_c2w = invert_rigid(capture.viewmats(gt=True))[frame_ids]
    return np.einsum("nij,nj->ni", true_c2w[:, :3, :3], scale * cam) + true_c2w[:, :3, 3], scale


def surface_errors(capture: Capture, points: np.ndarray, indices: list[int]) -> np.ndarray:
    """[N] distance (metres) of true-frame points [N, 3] to the true surface, scored in the view of
    ``indices`` that sees each point nearest its image centre; NaN where no view sees it."""
    errors = np.full(len(points), np.nan)
    best = np.full(len(points), np.inf)  # squared distance from the image centre, normalised
    for i in indices:
        intr = capture.frames[i].intrinsics
        cam = points @ capture.frames[i].gt_viewmat[:3, :3].T + capture.frames[i].gt_viewmat[:3, 3]
        rows, cols, inside = _pixels(cam, intr)
        depth = capture.gt_depth(i)
        hit = np.flatnonzero(inside)
        hit = hit[depth[rows[hit], cols[hit]] > 0]
        u = (cols[hit] + 0.5 - intr.cx) / intr.width
        v = (rows[hit] + 0.5 - intr.cy) / intr.height
        centrality = u * u + v * v
        better = centrality < best[hit]
        hit, r, c = hit[better], rows[hit][better], cols[hit][better]
        best[hit] = centrality[better]
        surface = backproject_zdepth(depth, intr.K())[r, c]
        normals = capture.gt_normal(i)
        if normals is None:
            errors[hit] = np.abs(cam[hit, 2] - surface[:, 2])
        else:
            n = normals_gl_to_cv(normals[r, c].astype(np.float64))
            errors[hit] = np.abs(((cam[hit] - surface) * n).sum(1))
    return errors


def completeness(capture: Capture, points: np.ndarray, indices: list[int]) -> tuple[float, ...]:
    """Share of true surface samples of the training views within each COMPLETENESS_RADII_M of a point [N, 3]."""
    samples = []
    for i in indices:
        depth = capture.gt_depth(i)
        cam = backproject_zdepth(depth, capture.frames[i].intrinsics.K())[::COMPLETENESS_STRIDE, ::COMPLETENESS_STRIDE]
        cam = cam[depth[::COMPLETENESS_STRIDE, ::COMPLETENESS_STRIDE] > 0]
        c2w = invert_rigid(capture.frames[i].gt_viewmat)
        samples.append(cam @ c2w[:3, :3].T + c2w[:3, 3])
    samples = np.concatenate(samples)
    if len(points) == 0 or len(samples) == 0:
        return tuple(0.0 for _ in COMPLETENESS_RADII_M)
    dist, _ = cKDTree(points).query(samples, distance_upper_bound=max(COMPLETENESS_RADII_M))
    return tuple(float((dist <= r).mean()) for r in COMPLETENESS_RADII_M)


def align_similarity(source_c2w: np.ndarray, target_c2w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (scale, rotation [3, 3], translation [3]) mapping the source cameras [F, 4, 4]
    onto the target ones: the rotation from all camera orientations (chordal mean), then scale
    and translation from the camera centres. Orientations fix the rotation even when the
    centres barely move (a lighthouse sweep); a scale is kept at 1 when the centres coincide."""
    m = (target_c2w[:, :3, :3] @ np.swapaxes(source_c2w[:, :3, :3], 1, 2)).sum(0)
    u, _, vt = np.linalg.svd(m)
    rot = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    src = source_c2w[:, :3, 3] @ rot.T
    dst = target_c2w[:, :3, 3]
    src_c, dst_c = src - src.mean(0), dst - dst.mean(0)
    spread = (src_c**2).sum()
    scale = float((src_c * dst_c).sum() / spread) if spread > 1e-12 else 1.0
    return scale, rot, dst.mean(0) - scale * src.mean(0)


def pose_errors(est_c2w: np.ndarray, true_c2w: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-frame rotation error [F] (degrees) and translation RMSE (metres) after ``align_similarity``."""
    scale, rot, trans = align_similarity(est_c2w, true_c2w)
    aligned_rot = rot @ est_c2w[:, :3, :3]
    rel = np.swapaxes(true_c2w[:, :3, :3], 1, 2) @ aligned_rot
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    centres = scale * est_c2w[:, :3, 3] @ rot.T + trans
    return np.degrees(np.arccos(cos)), float(np.sqrt(((centres - true_c2w[:, :3, 3]) ** 2).sum(1).mean()))


def _depth_at(capture: Capture, i: int, cam: np.ndarray) -> np.ndarray:
    """[N] true depth of frame i at the pixels camera-frame points [N, 3] fall in; NaN outside or invalid."""
    rows, cols, inside = _pixels(cam, capture.frames[i].intrinsics)
    out = np.full(len(cam), np.nan)
    depth = capture.gt_depth(i)
    values = depth[rows[inside], cols[inside]]
    out[np.flatnonzero(inside)] = np.where(values > 0, values, np.nan)
    return out


def _pixels(cam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row and column [N] of camera-frame points [N, 3] and whether they fall inside the image."""
    with np.errstate(divide="ignore", invalid="ignore"):
        cols = np.floor(intr.fx * cam[:, 0] / cam[:, 2] + intr.cx)
        rows = np.floor(intr.fy * cam[:, 1] / cam[:, 2] + intr.cy)
    inside = (cam[:, 2] > 0) & (cols >= 0) & (cols < intr.width) & (rows >= 0) & (rows < intr.height)
    rows = np.where(inside, rows, 0).astype(np.int64)
    cols = np.where(inside, cols, 0).astype(np.int64)
    return rows, cols, inside


def _percentile(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else float("nan")
