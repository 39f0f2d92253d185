"""Prior-quality levels and the inverse-depth space of the generator: each level's priors
measure the error its preset documents, in both spaces; the defaults are ``typical``; an
inverse-space prior is exactly affine in 1/z once its effects are off."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import lhgs.cli as cli
from lhgs.data import Capture
from lhgs.data.prior_depth import to_depth
from lhgs.eval.metrics.prior_metrics import depth_prior_error, normal_prior_error_deg
from lhgs.synth import DepthPriorConfig, NormalPriorConfig, SynthConfig, generate
from lhgs.synth.phone.prior_levels import DEFAULT_LEVEL, PRIOR_LEVELS, with_prior_level

SIZE = dict(width=80, height=60, frames=6)
ROOMS = ("playroom", "living_room", "studio")


def measured(tmp_path, level: str, space: str) -> tuple[float, float]:
    """(median AbsRel, mean normal error in degrees) over the frames of three rooms."""
    cfg = with_prior_level(SynthConfig(**SIZE), level)
    cfg = dataclasses.replace(cfg, depth_prior=dataclasses.replace(cfg.depth_prior, space=space))
    depth_err, normal_err = [], []
    for room in ROOMS:
        cap = Capture.load(generate(room, tmp_path / f"{level}-{space}", cfg))
        assert cap.prior_depth_space == space
        for i in range(len(cap)):
            err = depth_prior_error(cap.prior_depth(i), cap.gt_depth(i), space)
            assert level == "poor" or err["invalid_share"] <= 0.01  # a poor frame's fit can flip
            depth_err.append(err["abs_rel"])
            normal_err.append(normal_prior_error_deg(cap.prior_normal(i), cap.gt_normal(i)))
    return float(np.median(depth_err)), float(np.mean(normal_err))


@pytest.fixture(scope="module")
def errors(tmp_path_factory) -> dict[tuple[str, str], tuple[float, float]]:
    root = tmp_path_factory.mktemp("levels")
    return {(level, space): measured(root, level, space) for level in PRIOR_LEVELS for space in ("depth", "inverse")}


@pytest.mark.parametrize("space", ["depth", "inverse"])
@pytest.mark.parametrize("level", list(PRIOR_LEVELS))
def test_each_level_measures_the_error_it_documents(errors, level, space):
    abs_rel, normal_deg = errors[(level, space)]
    lo, hi = PRIOR_LEVELS[level].abs_rel
    assert lo <= abs_rel <= hi, f"{level} / {space}: AbsRel {abs_rel:.4f} outside [{lo}, {hi}]"
    lo, hi = PRIOR_LEVELS[level].normal_deg
    assert lo <= normal_deg <= hi, f"{level} / {space}: normal error {normal_deg:.2f} deg outside [{lo}, {hi}]"


def test_levels_are_ordered_and_poor_is_clearly_worse(errors):
    for space in ("depth", "inverse"):
        depth = [errors[(level, space)][0] for level in ("ideal", "good", "typical", "poor")]
        normal = [errors[(level, space)][1] for level in ("ideal", "good", "typical", "poor")]
        assert depth == sorted(depth) and normal == sorted(normal)
        assert depth[3] > 1.5 * depth[2] and normal[3] > 1.5 * normal[2]


def test_the_defaults_are_the_typical_level():
    preset = PRIOR_LEVELS[DEFAULT_LEVEL]
    assert DEFAULT_LEVEL == "typical"
    assert {k: getattr(DepthPriorConfig(), k) for k in preset.depth} == preset.depth
    assert {k: getattr(NormalPriorConfig(), k) for k in preset.normal} == preset.normal


def test_a_level_keeps_the_scale_shift_and_space():
    cfg = SynthConfig(depth_prior=DepthPriorConfig(space="inverse", scale_range=(1.0, 3.0)))
    poor = with_prior_level(cfg, "poor")
    assert poor.depth_prior.space == "inverse" and poor.depth_prior.scale_range == (1.0, 3.0)
    with pytest.raises(ValueError, match="known levels are ideal, good, typical, poor"):
        with_prior_level(cfg, "great")


def test_inverse_prior_without_effects_is_affine_in_inverse_depth(tmp_path):
    cfg = with_prior_level(SynthConfig(**SIZE, depth_prior=DepthPriorConfig(space="inverse")), "ideal")
    cap = Capture.load(generate("bedroom", tmp_path, cfg))
    meta = json.loads((cap.root / "transforms.json").read_text())
    assert meta["prior_depth_space"] == "inverse"
    info = cap.scene_info["depth_prior"]
    assert info["space"] == "inverse" and len(set(info["shift"])) == len(cap) and min(info["shift"]) >= 0.0
    for i in range(len(cap)):
        depth = cap.gt_depth(i)
        np.testing.assert_allclose(cap.prior_depth(i), info["scale"][i] / depth + info["shift"][i], rtol=2e-6)
        back, valid = to_depth(cap.prior_depth(i), info["scale"][i], info["shift"][i], "inverse")
        assert valid.all()
        np.testing.assert_allclose(back, depth, rtol=1e-5)


def test_depth_space_captures_keep_their_layout(tmp_path):
    root = generate("bedroom", tmp_path, SynthConfig(width=16, height=12, frames=2))
    assert "prior_depth_space" not in json.loads((root / "transforms.json").read_text())
    assert Capture.load(root).prior_depth_space == "depth"


def test_inverse_shift_that_crosses_the_prior_is_invalid_not_negative():
    prior = np.array([[0.5, 0.2, 0.1]])
    depth, valid = to_depth(prior, 1.0, 0.2, "inverse")  # 1/z = prior - 0.2: > 0, = 0, < 0
    assert valid.tolist() == [[True, False, False]] and depth.tolist() == [[pytest.approx(1 / 0.3), 0.0, 0.0]]


def test_cli_levels_and_space(tmp_path, capsys):
    argv = ["synth", "studio", "--out", str(tmp_path), "--res", "16x12", "--frames", "2"]
    assert cli.main(argv + ["--priors", "poor", "--prior-depth-space", "inverse"]) == 0
    cap = Capture.load(tmp_path / "studio")
    assert cap.prior_depth_space == "inverse"
    assert cap.scene_info["config"]["depth_prior"]["lowfreq_rel"] == PRIOR_LEVELS["poor"].depth["lowfreq_rel"]
    assert cli.main(argv + ["--priors", "great"]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "--priors" in err and "unknown level 'great'" in err and err.count("\n") == 1
