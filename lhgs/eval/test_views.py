"""Starting corrections of the test views, from their neighbouring training frames.

A method that refines poses or tones has moved its world away from the raw device poses (the
first training frame is the gauge, the others follow the drift it learned). A test view
rendered from its raw device pose would be judged in the wrong world. Device drift and
auto-exposure are smooth in time, so a test view starts from the corrections of the training
frames before and after it in capture order, linearly interpolated by frame index
(quaternions renormalised); a view at either end takes its one neighbour's.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from lhgs.eval.config import EvalConfig
from lhgs.eval.trained import Trained


def starting_corrections(trained: Trained, eval_cfg: EvalConfig) -> tuple[nn.Module, nn.Module]:
    """Pose and tone modules over the test views, started from their training neighbours' corrections."""
    train_ids, test_ids = trained.scene.train.frame_ids, trained.scene.test.frame_ids
    pose, tone = eval_cfg.ttr_pose.build(len(test_ids)), eval_cfg.ttr_tone.build(len(test_ids))
    pose.set_rows(interpolate_rows(trained.pose.rows(), train_ids, test_ids))
    tone.set_rows(interpolate_rows(trained.tone.rows(), train_ids, test_ids))
    return pose, tone


def neighbour_weights(train_ids: list[int], test_ids: list[int]) -> tuple[Tensor, Tensor, Tensor]:
    """(lo [T], hi [T], w [T]): positions in ``train_ids`` of each test frame's neighbours and the
    weight of ``hi``; frame ids are capture indices in capture order."""
    train = np.asarray(train_ids)
    hi = np.searchsorted(train, np.asarray(test_ids)).clip(0, len(train) - 1)
    lo = (hi - (train[hi] > np.asarray(test_ids))).clip(0, len(train) - 1)
    span = (train[hi] - train[lo]).astype(np.float64)
    w = np.where(span > 0, (np.asarray(test_ids) - train[lo]) / np.where(span > 0, span, 1.0), 0.0)
    return torch.as_tensor(lo), torch.as_tensor(hi), torch.as_tensor(w, dtype=torch.float32)


def interpolate_rows(rows: dict[str, Tensor], train_ids: list[int], test_ids: list[int]) -> dict[str, Tensor]:
    """Per-test-frame values [T, D] of per-training-frame ``rows`` [F, D]."""
    if not rows or not test_ids:
        return {}
    lo, hi, w = neighbour_weights(train_ids, test_ids)
    out = {name: (1 - w[:, None]) * table[lo] + w[:, None] * table[hi] for name, table in rows.items()}
    if "quats" in out:
        # The shorter way round: q and -q are one rotation.
        sign = torch.where((rows["quats"][lo] * rows["quats"][hi]).sum(-1, keepdim=True) < 0, -1.0, 1.0)
        mixed = (1 - w[:, None]) * rows["quats"][lo] + w[:, None] * sign * rows["quats"][hi]
        out["quats"] = torch.nn.functional.normalize(mixed, dim=-1)
    return out
