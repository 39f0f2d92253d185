"""Multi-view plane consensus on the analytic box room: per-frame smooth warps of the prior average
out over the frames that see each wall, and the consensus is switchable."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.init.scaffold.assembly import PlaneScaffold
from tests.fixtures.analytic_room import BOX_PLANES, box_plane_ids, warped_prior, write_room

# Relative amplitude of each frame's smooth warp of its prior depth.
WARP_REL = 0.02


def _wall_offset_errors(result) -> np.ndarray:
    """Median |n . x - d| (metres) of the plane points on each wall."""
    cloud = result.points
    means = cloud.means.astype(np.float64)
    walls = box_plane_ids(means)
    errors = []
    for wall, (n, d) in enumerate(BOX_PLANES):
        sel = (walls == wall) & (cloud.plane_ids >= 0)
        if sel.sum() > 100:
            errors.append(np.median(np.abs(means[sel] @ n - d)))
    return np.array(errors)


@pytest.fixture(scope="module")
def warped_room(tmp_path_factory):
    return write_room(tmp_path_factory.mktemp("warped"), prior_depth=warped_prior(WARP_REL))


def test_consensus_averages_out_per_frame_warps(warped_room):
    # Frame 0's exact prior sets the scale in both runs (no metric search), so that the wall
    # offsets measure the consensus alone, not how well the parallax fixes the global scale.
    consensus = PlaneScaffold(metric_scale=False).run(warped_room)
    literal = PlaneScaffold(plane_consensus=False, metric_scale=False).run(warped_room)
    assert consensus.stats["consensus_planes"] >= 4  # the four walls at least, seen by many frames
    with_consensus, per_frame = _wall_offset_errors(consensus), _wall_offset_errors(literal)
    # A 2 % warp at the box's 1.5-2 m is 3-4 cm; averaged over the frames it is a fraction of that.
    # Measured: 0.71 cm against 1.19 cm per frame (0.49 / 1.12 cm with the centre corrections'
    # looser 2 cm/s prior, which lets them take up more of the warps on this drift-free room).
    mean_depth_m = 1.8
    assert np.median(with_consensus) < 0.25 * WARP_REL * mean_depth_m
    assert np.median(with_consensus) < 0.7 * np.median(per_frame)


def test_consensus_keeps_exact_priors_exact(tmp_path):
    result = PlaneScaffold().run(write_room(tmp_path, n_frames=12))
    assert result.stats["consensus_planes"] >= 4
    assert np.max(_wall_offset_errors(result)) < 1e-3
