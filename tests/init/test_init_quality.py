"""Init quality metrics: known answers on the analytic room, and the similarity alignment."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lhgs.geometry.convention import invert_rigid
from lhgs.init.base import InitResult, PointCloud
from lhgs.init.quality import align_similarity, init_quality, pose_errors
from lhgs.init.random_box import RandomBox
from tests.fixtures.analytic_room import trace_box, write_room


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return write_room(tmp_path_factory.mktemp("q"), n_frames=8, width=48, height=36)


def _true_surface_cloud(capture, offset_m: float = 0.0) -> PointCloud:
    """Every pixel of every training view on the true walls, pushed ``offset_m`` along the ray."""
    pts, fids = [], []
    for i in capture.train_indices:
        fr = capture.frames[i]
        traced = trace_box(fr.gt_c2w_gl, fr.intrinsics.K(), fr.intrinsics.height, fr.intrinsics.width)
        origin = fr.gt_c2w_gl[:3, 3]
        d = traced.points_world - origin
        pts.append((traced.points_world + offset_m * d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3))
        fids.append(np.full(pts[-1].shape[0], i))
    means = np.concatenate(pts).astype(np.float32)
    return PointCloud(means, np.zeros_like(means), None, None, np.concatenate(fids).astype(np.int32))


def test_exact_surface_scores_perfectly(room):
    q = init_quality(room, InitResult(_true_surface_cloud(room)))
    assert q.accuracy_median_m < 1e-5 and q.completeness_2cm > 0.999
    assert q.accuracy_gauge_median_m < 1e-5 and q.gauge_scale == pytest.approx(1.0, abs=1e-4)


def test_offset_surface_has_known_accuracy(room):
    q = init_quality(room, InitResult(_true_surface_cloud(room, 0.03)))
    # a 3 cm push along the ray is 3 cm * cos(incidence) from the wall
    assert 0.015 < q.accuracy_median_m < 0.03 and q.accuracy_p90_m <= 0.03 + 1e-6
    assert q.completeness_2cm < 0.5 and q.completeness_5cm > 0.99


def test_random_init_is_far_worse(room):
    q = init_quality(room, RandomBox(num_points=20000).run(room))
    assert q.accuracy_median_m > 0.1 and q.completeness_2cm < 0.5


def test_similarity_alignment_recovers_a_known_transform():
    rng = np.random.default_rng(0)
    est = np.tile(np.eye(4), (10, 1, 1))
    est[:, :3, :3] = Rotation.random(10, random_state=1).as_matrix()
    est[:, :3, 3] = rng.standard_normal((10, 3))
    s, R, t = 2.5, Rotation.random(random_state=2).as_matrix(), np.array([1.0, -2.0, 0.5])
    true = est.copy()
    true[:, :3, :3] = R @ est[:, :3, :3]
    true[:, :3, 3] = s * est[:, :3, 3] @ R.T + t
    scale, rot, trans = align_similarity(est, true)
    assert scale == pytest.approx(s) and np.allclose(rot, R) and np.allclose(trans, t)
    rot_err, trans_rmse = pose_errors(est, true)
    assert rot_err.max() < 1e-4 and trans_rmse < 1e-9  # arccos near 1 resolves ~1e-6 degrees


def test_own_poses_are_scored(room):
    viewmats = room.viewmats(gt=True)
    q = init_quality(room, InitResult(_true_surface_cloud(room), viewmats=viewmats))
    assert q.rotation_error_max_deg < 1e-4 and q.translation_error_rmse_m < 1e-9
    assert q.accuracy_median_m < 1e-5 and invert_rigid(viewmats).shape == viewmats.shape
