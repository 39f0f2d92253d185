"""ARKit+COLMAP on a generated synthetic room: triangulated points lie on the true surfaces.

Pose drift is switched off so that the test measures the triangulation itself: with drift,
the points inherit the device-pose error by construction (that is the paper's point). The
room is rendered at 320x240: at 160x120 a 20-30 cm lighthouse baseline gives about 1 m of
depth per pixel of disparity at 3 m, and the median error is about 4 cm (docs/benchmarks.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lhgs.data.capture import Capture
from lhgs.init.sfm.arkit_colmap import ArkitColmapInit
from lhgs.synth import generate
from lhgs.synth.config import DriftConfig, SynthConfig


@pytest.fixture(scope="module")
def living_room(tmp_path_factory) -> Capture:
    cfg = dataclasses.replace(SynthConfig(), frames=24, width=320, height=240, drift=DriftConfig(0.0, 0.0))
    return Capture.load(generate("living_room", tmp_path_factory.mktemp("synth"), cfg))


def z_errors_m(capture: Capture, means: np.ndarray, frame: int) -> np.ndarray:
    """[P] |z - true depth| of each point along its pixel ray in ``frame`` (inf where unseen).

    It bounds the point's distance to the true surface from above, up to the pixel footprint.
    """
    V, K = capture.frames[frame].gt_viewmat, capture.frames[frame].intrinsics.K()
    cam = means @ V[:3, :3].T + V[:3, 3]  # [P, 3] OpenCV camera frame
    z = np.where(cam[:, 2] > 1e-6, cam[:, 2], np.nan)
    col = np.floor(cam[:, 0] / z * K[0, 0] + K[0, 2])
    row = np.floor(cam[:, 1] / z * K[1, 1] + K[1, 2])
    depth = capture.gt_depth(frame)
    seen = np.isfinite(z) & (col >= 0) & (col < depth.shape[1]) & (row >= 0) & (row < depth.shape[0])
    gt = np.zeros(len(means))
    gt[seen] = depth[row[seen].astype(int), col[seen].astype(int)]
    return np.where(seen & (gt > 0), np.abs(z - gt), np.inf)


def test_triangulated_points_lie_on_the_true_surfaces(living_room):
    pts = ArkitColmapInit().run(living_room).points
    assert len(pts) > 200
    # Distance to the nearest true surface seen by any training view.
    errors = np.min([z_errors_m(living_room, pts.means, f) for f in living_room.train_indices], axis=0)
    assert np.isfinite(errors).mean() > 0.95
    assert np.median(errors) < 0.02
