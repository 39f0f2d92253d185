"""AbsRel of a rendered depth map against the true one.

Both maps are z-depth (distance along the camera's optical axis, not along the ray) in
metres; a method that renders ray distance must convert before scoring.
"""

from __future__ import annotations

import numpy as np


def abs_rel(pred_depth, gt_depth, mask=None) -> float | None:
    """Mean of |pred - gt| / gt over the valid pixels of [H, W] z-depth maps (metres).

    A pixel is valid where gt is finite and > 0 (no surface, or no ground truth, is
    stored as 0, inf or NaN) and ``mask`` ([H, W] bool, optional) is True. Returns None
    when no pixel is valid, so an empty view never puts NaN into a table. A non-finite
    prediction at a valid pixel is an error, not a pixel to skip: skipping it would let
    a method score well by not answering.
    """
    pred = _as_numpy(pred_depth)
    gt = _as_numpy(gt_depth)
    if pred.shape != gt.shape:
        raise ValueError(f"pred depth {pred.shape} and gt depth {gt.shape} differ in shape")
    valid = np.isfinite(gt) & (gt > 0)
    if mask is not None:
        mask = _as_numpy(mask).astype(bool)
        if mask.shape != gt.shape:
            raise ValueError(f"mask {mask.shape} and gt depth {gt.shape} differ in shape")
        valid &= mask
    if not valid.any():
        return None
    bad = int((~np.isfinite(pred[valid])).sum())
    if bad:
        raise ValueError(f"pred depth is not finite at {bad} valid pixels")
    return float(np.mean(np.abs(pred[valid] - gt[valid]) / gt[valid]))


def _as_numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)
