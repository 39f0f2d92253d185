"""AbsRel on hand-computed maps: only pixels with finite, positive ground truth (and in the
mask) count; no valid pixel gives None; a non-finite prediction there is an error."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lhgs.eval.metrics.depth_metrics import abs_rel


def test_known_values_and_validity():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[1.5, 2.0], [3.0, 7.0]])  # errors 0.5, 0, 0.25; the last pixel has no gt
    assert abs_rel(pred, gt) == pytest.approx((0.5 + 0.0 + 0.25) / 3)
    gt_inf = gt.copy()
    gt_inf[0, 1] = np.inf
    assert abs_rel(pred, gt_inf) == pytest.approx((0.5 + 0.25) / 2)
    gt_nan = gt.copy()
    gt_nan[0, 0] = np.nan
    mask = np.array([[True, True], [False, True]])
    assert abs_rel(pred, gt_nan, mask) == pytest.approx(0.0)  # only (0, 1) is left
    assert abs_rel(torch.tensor(pred), torch.tensor(gt)) == pytest.approx(0.25)


def test_no_valid_pixel_is_none():
    pred = np.ones((3, 4))
    assert abs_rel(pred, np.zeros((3, 4))) is None
    assert abs_rel(pred, np.ones((3, 4)), mask=np.zeros((3, 4), dtype=bool)) is None


def test_non_finite_prediction_at_valid_pixel_raises():
    gt = np.ones((2, 2))
    pred = np.array([[1.0, np.nan], [1.0, 1.0]])
    with pytest.raises(ValueError, match="1 valid pixels"):
        abs_rel(pred, gt)
    gt[0, 1] = 0.0
    assert abs_rel(pred, gt) == 0.0  # NaN where there is no ground truth is fine
