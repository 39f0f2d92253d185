"""LighthouseGS with every loss term's fused pass: a run is reproducible, and it follows the torch
form's run (the passes agree to ~1e-7 a step, so after 20 steps the two sets stay close)."""

from __future__ import annotations

import pytest
import torch

from lhgs.data.capture import Capture
from lhgs.train.config import build_modules, load_train_config
from lhgs.train.loop import train
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)

TERMS = ("photometric", "normal_cos", "normal_smooth", "depth_normal")
BASE = ["init.target_points=3000", "backend.name=cpu", "steps=20"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Capture:
    return Capture.load(smoke_capture(tmp_path_factory.mktemp("capture"), frames=12, width=48, height=36))


def _params(trained):
    return {k: v.detach().clone() for k, v in trained.model.tensors().items()}


def test_fused_runs_repeat_bit_for_bit_and_follow_the_torch_form(capture):
    fused_cfg = load_train_config("lighthousegs", "smoke", BASE + ["fused_losses=true"])
    assert all(build_modules(fused_cfg).regularizers[t].fused for t in TERMS)
    first, second = train(capture, fused_cfg), train(capture, fused_cfg)
    reference = train(capture, load_train_config("lighthousegs", "smoke", BASE))
    a, b, ref = _params(first), _params(second), _params(reference)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert first.photometric.fused  # test-time refinement minimises the same form
    # Adam's first steps move by ~lr whatever the gradient's size, so a gradient near 0 that
    # differs in its last bits moves a parameter the other way: compare the sets, not each value.
    for k in a:
        if a[k].shape == ref[k].shape:
            gap = (a[k] - ref[k]).abs().mean().item()
            assert gap <= 0.01 * ref[k].abs().mean().item() + 1e-6, (k, gap)
