"""Every pose and tone entry keeps the per-frame correction protocol (lhgs.context.correction):
it builds the correction of F frames at identity, whose rows round-trip, and an optimiser or None."""

from __future__ import annotations

import pytest
import torch

from lhgs.registry import entries


@pytest.mark.parametrize("slot,name", [(s, n) for s in ("pose", "tone") for n in sorted(entries(s))])
def test_each_entry_is_a_per_frame_correction(slot, name):
    config = entries(slot)[name]()
    module = config.build(3)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(0.01 * torch.randn(p.shape, generator=torch.Generator().manual_seed(0)))
    rows = module.rows()
    assert all(t.shape[0] == 3 for t in rows.values())
    # What the test views do with their training neighbours' rows: another correction takes them.
    other = config.build(3)
    other.set_rows(rows)
    for k, v in rows.items():
        torch.testing.assert_close(other.rows()[k], v)
    opt = config.optimizer(module, 10)
    assert opt is None or (callable(opt.step) and callable(opt.zero_grad))
    # At identity a correction changes nothing.
    fresh, ids = config.build(3), torch.arange(3)
    if slot == "pose":
        viewmats = torch.eye(4).repeat(3, 1, 1)
        torch.testing.assert_close(fresh(viewmats, ids), viewmats)
    else:
        image = torch.rand(3, 4, 5, 3)
        torch.testing.assert_close(fresh(image, ids), image)
