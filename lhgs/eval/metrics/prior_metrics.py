"""The error of a capture's monocular priors against its ground truth (synthetic scenes).

Depth: AbsRel, mean |z_fit - z| / z over the pixels with a true depth, after the frame's
least-squares affine map in the prior's own space (``lhgs.data.prior_depth``), as
relative-depth papers report it; pixels the fitted map cannot invert (inverse space,
prior <= shift) count as invalid and are reported apart. Normals: the mean angle between
prior and true unit normals, degrees.
"""

from __future__ import annotations

import numpy as np

from lhgs.data.prior_depth import fit_affine, to_depth


def depth_prior_error(prior: np.ndarray, depth_m: np.ndarray, space: str) -> dict[str, float]:
    """{"abs_rel", "invalid_share"} of one frame's prior [H, W] against true z-depth [H, W] (metres)."""
    mask = np.isfinite(depth_m) & (depth_m > 0) & np.isfinite(prior)
    scale, shift = fit_affine(prior, depth_m, space, mask)
    fitted, valid = to_depth(prior, scale, shift, space)
    use = mask & valid
    abs_rel = float(np.mean(np.abs(fitted[use] - depth_m[use]) / depth_m[use])) if use.any() else float("nan")
    return {"abs_rel": abs_rel, "invalid_share": float(1.0 - use.sum() / max(mask.sum(), 1))}


def normal_prior_error_deg(prior: np.ndarray, normals: np.ndarray) -> float:
    """Mean angle (degrees) between prior and true unit normals [H, W, 3] where both are set."""
    both = (np.linalg.norm(prior, axis=-1) > 0) & (np.linalg.norm(normals, axis=-1) > 0)
    cos = np.clip((prior[both] * normals[both]).sum(-1), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).mean()) if both.any() else float("nan")
