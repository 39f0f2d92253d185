"""The ``stable`` strategy: the image-overlap test and the keep rule for oversized opaque
Gaussians, with its pre-reset opacity record."""

from __future__ import annotations

import math

import pytest
import torch

from lhgs.context.setup import SetupContext
from lhgs.errors import ConfigError
from lhgs.registry import build_config
from lhgs.strategy import overlap
from lhgs.strategy.adc import ADC
from lhgs.strategy.overlap import views_containing
from lhgs.strategy.stable import Stable
from tests.strategy.test_strategy_adc import HIGH, LOW, H, W, cameras, make_model, post, x_grads


def yaw_pi() -> torch.Tensor:
    """World-to-camera of a camera at the origin looking down world -z."""
    T = torch.eye(4)
    T[0, 0] = T[2, 2] = -1.0
    return T


def shifted(x_m: float) -> torch.Tensor:
    T = torch.eye(4)
    T[0, 3] = x_m
    return T


# Two views look down +z, one down -z: a point at z = +3 is seen twice, one at z = -3 once.
TRAIN = cameras(torch.stack([torch.eye(4), yaw_pi(), shifted(0.2)]))
FRONT, BACK = [0.0, 0.0, 3.0], [0.0, 0.0, -3.0]


def test_views_containing_counts_views_whose_image_holds_the_centre():
    # Focal 50 px, principal point (W/2, H/2) = (50, 30); view 2 sees points 0.2 m further right.
    z = 3.0
    points = torch.tensor([
        FRONT, BACK,
        [(0.0 - W / 2) * z / 50, 0.0, z],  # u = 0 exactly in view 0 (inside); view 2 shifts it right
        [(W - W / 2) * z / 50, 0.0, z],  # u = W in view 0 (outside); view 2: u = W + 3.3 (outside)
        [0.0, 0.0, 0.005],  # before the near plane of views 0 and 2
        [0.0, (H - H / 2) * z / 50 - 1e-3, z],  # v just below H in views 0 and 2
    ])
    assert views_containing(points, TRAIN, near_m=0.01).tolist() == [2, 1, 2, 0, 0, 2]


def test_views_containing_is_the_same_in_chunks(monkeypatch):
    g = torch.Generator().manual_seed(0)
    points = torch.randn(500, 3, generator=g) * 3
    whole = views_containing(points, TRAIN, 0.01)
    monkeypatch.setattr(overlap, "CHUNK", 7)
    torch.testing.assert_close(views_containing(points, TRAIN, 0.01), whole)
    assert views_containing(points[:0], TRAIN, 0.01).shape == (0,)


def test_oversized_opaque_gaussians_in_the_overlap_are_kept():
    # 0: oversized, opaque, seen twice -> kept; 1: oversized, 0.3 -> pruned;
    # 2: oversized, opaque, seen once -> pruned; 3: small, opaque -> not a candidate.
    means = [FRONT, [0.1, 0.0, 3.0], BACK, [0.2, 0.0, 3.0]]
    scales, opacities = [0.5, 0.5, 0.5, 0.005], [0.9, 0.3, 0.9, 0.9]
    model = make_model(means, scales, opacities)
    state = Stable().initialize_state(SetupContext(scene_scale=1.0))
    post(Stable(), model, state, 3100, x_grads([LOW] * 4), train_cameras=TRAIN)
    assert state["last_refine"] == {"step": 3100, "cloned": 0, "split": 0, "pruned": 2, "kept_stable": 1}
    torch.testing.assert_close(model.means.detach(), torch.tensor([FRONT, [0.2, 0.0, 3.0]]))
    # ADC prunes all three oversized Gaussians.
    adc_model = make_model(means, scales, opacities)
    post(ADC(), adc_model, ADC().initialize_state(SetupContext(scene_scale=1.0)), 3100, x_grads([LOW] * 4),
         train_cameras=TRAIN)
    assert len(adc_model) == 1


def test_low_opacity_pruning_is_unchanged():
    model = make_model([FRONT, FRONT], [0.005, 0.5], [0.001, 0.004])
    state = Stable(keep_opacity=0.0).initialize_state(SetupContext(scene_scale=1.0))  # even a keep-everything threshold
    post(Stable(keep_opacity=0.0), model, state, 3100, x_grads([LOW, LOW]), train_cameras=TRAIN)
    assert len(model) == 0 and state["last_refine"]["kept_stable"] == 0


def test_the_first_prune_after_a_reset_judges_by_the_pre_reset_opacity():
    stable = Stable()
    # 0: large (not oversized), split at 3100, which moves it behind the others;
    # 1: oversized, 0.9 before the reset; 2: oversized, 0.3 before the reset.
    model = make_model([[-0.1, 0.0, 3.0], [0.1, 0.0, 3.0], [0.05, 0.0, 3.0]], [0.05, 0.5, 0.5], [0.5, 0.9, 0.3])
    state = stable.initialize_state(SetupContext(scene_scale=1.0))
    post(stable, model, state, 3000, x_grads([LOW] * 3), train_cameras=TRAIN)  # refine, then reset
    assert state["n_resets"] == 1 and len(model) == 3
    assert model.opacities.max().item() == pytest.approx(0.01)
    torch.testing.assert_close(state["pre_reset_opacity"], torch.tensor([0.5, 0.9, 0.3]))
    post(stable, model, state, 3100, x_grads([HIGH, LOW, LOW]), train_cameras=TRAIN)
    assert state["last_refine"] == {"step": 3100, "cloned": 0, "split": 1, "pruned": 1, "kept_stable": 1}
    assert model.means[0].tolist() == pytest.approx([0.1, 0.0, 3.0])  # the 0.9 one, not the 0.3 one
    assert len(model) == 3 and state["pre_reset_opacity"] is None
    # The record was used once: at the next prune the kept Gaussian's 0.01 fails the test.
    post(stable, model, state, 3200, x_grads([LOW] * 3), train_cameras=TRAIN)
    assert state["last_refine"]["kept_stable"] == 0 and len(model) == 2
    assert (model.scales.max(dim=-1).values < 0.1).all()


def test_adc_prunes_right_after_a_reset():
    model = make_model([[0.1, 0.0, 3.0]], [0.5], [0.9])
    state = ADC().initialize_state(SetupContext(scene_scale=1.0))
    post(ADC(), model, state, 3000, x_grads([LOW]), train_cameras=TRAIN)
    post(ADC(), model, state, 3100, x_grads([LOW]), train_cameras=TRAIN)
    assert len(model) == 0


def test_two_resets_without_a_prune_keep_the_larger_record():
    stable = Stable(refine_every=7000)  # resets at 3000 and 6000, first prune at 7000
    model = make_model([FRONT], [0.5], [0.9])
    state = stable.initialize_state(SetupContext(scene_scale=1.0))
    post(stable, model, state, 3000, x_grads([LOW]), train_cameras=TRAIN)
    model.params["opacities"].data.fill_(math.log(0.2 / 0.8))
    post(stable, model, state, 6000, x_grads([LOW]), train_cameras=TRAIN)
    torch.testing.assert_close(state["pre_reset_opacity"], torch.tensor([0.9]))
    post(stable, model, state, 7000, x_grads([LOW]), train_cameras=TRAIN)
    assert len(model) == 1 and state["last_refine"]["kept_stable"] == 1


def test_config_loads_with_adc_fields_and_validates():
    cfg = build_config("strategy", {"name": "stable", "grow_grad2d": 8e-4, "keep_opacity": 0.6, "overlap_views": 3})
    assert isinstance(cfg, Stable) and isinstance(cfg, ADC) and cfg.keep_opacity == 0.6 and cfg.grow_grad2d == 8e-4
    with pytest.raises(ConfigError, match="overlap_views"):
        build_config("strategy", {"name": "stable", "overlap_views": 0})
    with pytest.raises(ConfigError, match="keep_opacity"):
        build_config("strategy", {"name": "stable", "keep_opacity": 1.5})
