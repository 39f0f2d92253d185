"""Scoring from disk: one path for every method.

``score_views`` reads a predictions folder (``lhgs.eval.predictions``) and the capture, and
computes per view PSNR, SSIM, LPIPS (when weights are configured), depth AbsRel (where the
capture has ground-truth depth) and, where it has true poses, the pose error of the views;
``score_corrections`` scores training-frame poses and tones written by the trainer. Ground
truth is brought to the prediction's size with the area filter that training used (depth:
nearest, since 0 means "no value").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from lhgs.data.capture import Capture
from lhgs.data.resize import resize
from lhgs.eval.metrics.depth_metrics import abs_rel
from lhgs.eval.metrics.image_metrics import psnr, ssim
from lhgs.eval.metrics.lpips import Unavailable
from lhgs.eval.metrics.pose_metrics import pose_errors
from lhgs.eval.metrics.tone_metrics import tone_errors
from lhgs.eval.predictions import read_views

# The per-view metrics of a predictions folder, each averaged over its views.
IMAGE_METRICS = ("psnr", "ssim", "lpips", "depth_abs_rel")


def score_views(capture: Capture, folder: Path, lpips_model: Any) -> dict[str, Any]:
    """Per-view lists and their means under plain names (``psnr``, ``ssim``, ``lpips``, ...)."""
    views = read_views(folder)
    per_view: dict[str, list] = {"frame": [], "psnr": [], "ssim": [], "lpips": [], "depth_abs_rel": []}
    for view in views:
        size = (view["width"], view["height"])
        pred = cv2.imread(str(folder / view["image"]), cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32) / 255.0
        gt = resize(capture.image(view["frame"]), size, cv2.INTER_AREA)
        per_view["frame"].append(view["frame"])
        per_view["psnr"].append(psnr(pred, gt))
        per_view["ssim"].append(ssim(pred, gt))
        if not isinstance(lpips_model, Unavailable):
            with torch.no_grad():
                as_batch = [torch.as_tensor(np.ascontiguousarray(x)).permute(2, 0, 1)[None] for x in (pred, gt)]
                per_view["lpips"].append(float(lpips_model(*as_batch)))
        gt_depth = capture.gt_depth(view["frame"])
        if gt_depth is not None:
            per_view["depth_abs_rel"].append(abs_rel(np.load(folder / view["depth"]),
                                                     resize(gt_depth, size, cv2.INTER_NEAREST)))
    out: dict[str, Any] = {"per_view": per_view}
    for name in IMAGE_METRICS:
        values = [v for v in per_view[name] if v is not None]
        out[name] = float(np.mean(values)) if values else None
    if isinstance(lpips_model, Unavailable):
        out["lpips_unavailable"] = lpips_model.reason
    out["gain"] = [v["gain"] for v in views]
    out["bias"] = [v["bias"] for v in views]
    out["viewmats"] = [v["viewmat"] for v in views]
    return out


def score_poses(capture: Capture, frames: list[int], viewmats: list) -> dict[str, Any] | None:
    """Pose errors (deg, cm) of estimated world-to-camera poses of ``frames`` after removing the gauge."""
    if not capture.has_gt_poses or not frames:
        return None
    gt = capture.viewmats(frames, gt=True)
    return pose_errors(np.asarray(viewmats, dtype=np.float64), gt)


def score_tone(capture: Capture, frames: list[int], gains: list, biases: list) -> dict[str, Any] | None:
    """Tone error of display gains / biases of ``frames`` against the recorded linear exposure."""
    exposures = [capture.frames[i].exposure for i in frames]
    if not frames or any(e is None for e in exposures):
        return None
    true = np.array([e.gain for e in exposures])
    return tone_errors(np.asarray(gains), np.asarray(biases), true)
