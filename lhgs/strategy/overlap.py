"""The image-overlap test of stable pruning: in how many training views a point projects inside
the image.

A point counts for a view when it lies in front of the near plane and its pinhole projection
falls inside the image rectangle [0, width) x [0, height) (pixel units, gsplat's convention that
pixel centres sit at +0.5). Only the centre is tested, not the footprint, so the count does not
depend on the Gaussian's size, which is what makes it a candidate in the first place.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lhgs.context.cameras import Cameras

# Points per batch: bounds the [F, chunk, 3] camera-frame tensor to a few tens of MB.
CHUNK = 1 << 16


def views_containing(points: Tensor, cameras: Cameras, near_m: float) -> Tensor:
    """[K] int: for each world point [K, 3] (metres), the number of ``cameras`` whose image holds it."""
    counts = [_count(chunk, cameras, near_m) for chunk in points.split(CHUNK)]
    return torch.cat(counts) if counts else points.new_zeros(0, dtype=torch.long)


def _count(points: Tensor, cameras: Cameras, near_m: float) -> Tensor:
    viewmats = cameras.viewmats.to(points)  # [F, 4, 4] world-to-camera, OpenCV
    Ks = cameras.Ks.to(points)  # [F, 3, 3]
    cam = torch.einsum("fij,kj->fki", viewmats[:, :3, :3], points) + viewmats[:, None, :3, 3]  # [F, K, 3]
    z = cam[..., 2]
    safe_z = torch.where(z > near_m, z, torch.ones_like(z))
    u = Ks[:, None, 0, 0] * cam[..., 0] / safe_z + Ks[:, None, 0, 2]  # [F, K] pixels
    v = Ks[:, None, 1, 1] * cam[..., 1] / safe_z + Ks[:, None, 1, 2]
    inside = (z > near_m) & (u >= 0) & (u < cameras.width) & (v >= 0) & (v < cameras.height)
    return inside.sum(dim=0)
