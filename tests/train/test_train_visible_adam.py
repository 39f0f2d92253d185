"""A run with visible-only Adam: the loop hands the model the Gaussians its step's view saw, and the
run repeats to the bit; it differs from plain Adam's run (the option does something)."""

from __future__ import annotations

import pytest
import torch

from lhgs.data.capture import Capture
from lhgs.model.gaussians import GaussianModel
from lhgs.train.config import load_train_config
from lhgs.train.loop import train
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)

BASE = ["init.target_points=2000", "backend.name=cpu", "steps=12"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Capture:
    return Capture.load(smoke_capture(tmp_path_factory.mktemp("capture"), frames=10, width=48, height=36))


def test_the_loop_passes_each_steps_visibility_and_the_run_repeats(capture, monkeypatch):
    seen: list[torch.Tensor] = []
    step = GaussianModel.step

    def recording(self, visible=None, out_of_view=frozenset()):
        seen.append(visible.clone())
        step(self, visible, out_of_view)

    monkeypatch.setattr(GaussianModel, "step", recording)
    cfg = load_train_config("3dgs", "smoke", BASE + ["optim.visible_adam=true"])
    first = train(capture, cfg)
    assert len(seen) == 12 and all(v.dtype == torch.bool and len(v) == len(first.model) for v in seen[-1:])
    assert any(0 < v.sum() < len(v) for v in seen)  # a view sees part of the room
    second = train(capture, cfg)
    plain = train(capture, load_train_config("3dgs", "smoke", BASE))
    a, b, ref = (t.model.tensors() for t in (first, second, plain))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert any(a[k].shape != ref[k].shape or not torch.equal(a[k], ref[k]) for k in a)
    assert all(torch.isfinite(v).all() for v in a.values())


def test_the_loop_names_the_parameters_its_terms_reach_out_of_view(capture, monkeypatch):
    every: list[frozenset] = []
    step = GaussianModel.step

    def recording(self, visible=None, out_of_view=frozenset()):
        every.append(out_of_view)
        step(self, visible, out_of_view)

    monkeypatch.setattr(GaussianModel, "step", recording)
    train(capture, load_train_config("lighthousegs", "smoke", BASE[:2] + ["steps=2", "optim.visible_adam=true",
                                                                           "optim.visible_adam_terms=true"]))
    assert every == [frozenset({"scales"})] * 2  # the flatness term's
    train(capture, load_train_config("lighthousegs", "smoke", BASE[:2] + ["steps=1", "regularizer.flatness.weight=0"]))
    assert every[-1] == frozenset()
