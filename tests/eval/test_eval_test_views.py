"""Starting corrections of test views from their training neighbours: linear weights by frame
index, copies at the ends, and quaternions mixed the short way round and renormalised."""

from __future__ import annotations

import math

import torch

from lhgs.eval.test_views import interpolate_rows, neighbour_weights


def z_quat(angle_rad: float) -> torch.Tensor:
    """[4] unit quaternion (w, x, y, z) of a turn by ``angle_rad`` about z."""
    return torch.tensor([math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)])


def test_halfway_frame_gets_the_average():
    lo, hi, w = neighbour_weights([0, 2, 4, 8], [1, 3, 6])
    assert lo.tolist() == [0, 1, 2] and hi.tolist() == [1, 2, 3]
    torch.testing.assert_close(w, torch.tensor([0.5, 0.5, 0.5]))
    rows = {"trans": torch.tensor([[0.0, 0, 0], [2.0, 4, 0], [4.0, 0, 2], [0.0, 0, 0]])}
    out = interpolate_rows(rows, [0, 2, 4, 8], [1, 3, 6])
    torch.testing.assert_close(out["trans"], torch.tensor([[1.0, 2, 0], [3.0, 2, 1], [2.0, 0, 1]]))


def test_weight_follows_frame_index():
    out = interpolate_rows({"biases": torch.tensor([[0.0], [4.0]])}, [10, 14], [11, 13])
    torch.testing.assert_close(out["biases"], torch.tensor([[1.0], [3.0]]))


def test_frames_at_the_ends_copy_their_neighbour():
    rows = {"log_gains": torch.tensor([[0.1, 0.2, 0.3], [0.5, 0.6, 0.7]])}
    out = interpolate_rows(rows, [3, 5], [0, 1, 9])
    torch.testing.assert_close(out["log_gains"], rows["log_gains"][[0, 0, 1]])
    lo, hi, w = neighbour_weights([3, 5], [0, 9])
    assert lo.tolist() == [0, 1] and hi.tolist() == [0, 1] and w.tolist() == [0.0, 0.0]


def test_single_training_frame_is_copied_everywhere():
    rows = {"trans": torch.tensor([[1.0, 2.0, 3.0]])}
    out = interpolate_rows(rows, [4], [0, 7])
    torch.testing.assert_close(out["trans"], rows["trans"].repeat(2, 1))


def test_quaternions_take_the_short_way():
    # Neighbours at 0 and 60 deg about z, the second stored as -q (the same rotation): the halfway
    # frame must be at 30 deg. The naive mix of q and -q would be near 150 deg instead.
    rows = {"quats": torch.stack([z_quat(0.0), -z_quat(math.radians(60))])}
    out = interpolate_rows(rows, [0, 2], [1])["quats"][0]
    assert torch.isclose(out.norm(), torch.tensor(1.0), atol=1e-6)
    want = z_quat(math.radians(30))
    assert min((out - want).abs().max(), (out + want).abs().max()) < 1e-6


def test_opposite_quaternions_of_one_rotation_stay_that_rotation():
    q = torch.nn.functional.normalize(torch.tensor([0.9, 0.1, -0.3, 0.2]), dim=0)
    out = interpolate_rows({"quats": torch.stack([q, -q])}, [0, 4], [1, 2, 3])["quats"]
    torch.testing.assert_close(out.norm(dim=-1), torch.ones(3))
    signs = torch.sign((out * q).sum(-1, keepdim=True))
    torch.testing.assert_close(out * signs, q.expand(3, 4), atol=1e-6, rtol=0)


def test_no_rows_or_no_test_frames_give_nothing():
    assert interpolate_rows({}, [0, 1], [2]) == {}
    assert interpolate_rows({"trans": torch.zeros(2, 3)}, [0, 1], []) == {}
