"""The scene scale (metres): the unit of the means' learning rate and of the strategies' size
thresholds (grow by clone or split, prune as oversized).

Two rules. ``cameras`` is gsplat's and graphdeco's: 1.1 x the largest distance of a camera
centre from their centroid, right for captures that circle an object. A lighthouse sweep turns
the phone on the spot, so its centres span the 20-30 cm of an arm's swing whatever the room's
size, and that rule gives a quarter of a metre for a room of several. ``points`` takes the scale
from the scene itself: 1.1 x the 90th percentile of the initial points' distances from their
median, the same kind of radius, of the room the init saw (the plane scaffold's walls, in the
paper's setup). The percentile keeps a few stray points (an SfM outlier, a window's far side)
from setting it; the median centre does the same for the centre.
"""

from __future__ import annotations

import numpy as np
from torch import Tensor

from lhgs.render.colour.normals import camera_centres

POINTS_PERCENTILE = 90.0


def of_rule(rule: str, viewmats: Tensor, means: np.ndarray) -> float:
    """The scale of ``rule`` ("cameras" or "points"): from the training cameras' world-to-camera
    ``viewmats`` [F, 4, 4] or the init's points ``means`` [N, 3]."""
    scale = from_points(means) if rule == "points" else from_cameras(viewmats)
    if not scale > 0:  # one camera, or every point at one place: no size to read
        raise ValueError(f"scene_scale_rule = {rule!r} gives {scale} m on this capture: set scene_scale")
    return scale


def from_cameras(viewmats: Tensor) -> float:
    """gsplat's rule on world-to-camera ``viewmats`` [F, 4, 4]."""
    centres = camera_centres(viewmats)
    return float(1.1 * (centres - centres.mean(0)).norm(dim=1).max())


def from_points(means: np.ndarray) -> float:
    """The rule of the scene's own points ``means`` [N, 3] (metres); 0 for no points."""
    if len(means) == 0:
        return 0.0
    pts = np.asarray(means, dtype=np.float64)
    radii = np.linalg.norm(pts - np.median(pts, axis=0), axis=1)
    return float(1.1 * np.percentile(radii, POINTS_PERCENTILE))
