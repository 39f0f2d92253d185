"""Leaving out what a scene does not need: modules without effect on a scene (tone correction
without exposure change, pose refinement on exact poses, terms whose prior is missing) are
switched off in the effective config, and a row that then equals another is not launched."""

from __future__ import annotations

import textwrap

from lhgs.sweep.facts import SceneFacts, capture_facts, facts_of
from lhgs.sweep.grid import load_grid
from lhgs.sweep.plan import effective_config, plan
from lhgs.train.config import load_train_config

GRID = '''
    [base]
    method = "3dgs"
    [grid]
    "tone.name" = ["off", "affine"]
    [[scene]]
    room = "playroom"
    name = "steady"
    synth = { "exposure.strength" = 0.0, "exposure.wb_walk_per_sqrt_s" = 0.0 }
    [[scene]]
    room = "playroom"
    name = "auto"
'''


def test_tone_rows_are_reused_where_exposure_does_not_change(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(textwrap.dedent(GRID))
    grid = load_grid(path)
    facts = {s.label: facts_of(s) for s in {r.scene.label: r.scene for r in grid.runs}.values()}
    assert facts["steady"].exposure_varies is False and facts["auto"].exposure_varies is True
    planned = plan(grid, facts, tmp_path / "out")
    actions = {(p.spec.scene.label, p.spec.label): (p.action, p.source == planned[0].run_id) for p in planned}
    assert actions[("steady", "tone.name=off")] == ("launch", True)
    assert actions[("steady", "tone.name=affine")] == ("reuse", True)  # shows the tone-off run
    assert actions[("auto", "tone.name=off")][0] == actions[("auto", "tone.name=affine")][0] == "launch"
    reused = next(p for p in planned if p.action == "reuse")
    assert reused.reasons == ["tone affine: no exposure change on this scene"]


def test_pose_refinement_and_prior_terms_off_where_they_cannot_act():
    cfg = load_train_config("lighthousegs", "smoke")
    effective, reasons = effective_config(cfg, SceneFacts(exposure_varies=True, poses_exact=True, prior_normal=False))
    assert effective.pose == {"name": "off"} and effective.tone == cfg.tone
    assert "normal_cos" not in effective.regularizer and "photometric" in effective.regularizer
    assert any(r.startswith("pose residual") for r in reasons) and any("no normal prior" in r for r in reasons)
    same, none = effective_config(cfg, SceneFacts())
    assert same is cfg and none == []


def test_capture_facts_read_the_metadata(tmp_path):
    from lhgs.data.capture import Capture
    from tests.fixtures.train_scenes import smoke_capture

    facts = capture_facts(Capture.load(smoke_capture(tmp_path / "c", frames=6, width=32, height=24)))
    assert facts.exposure_varies and not facts.poses_exact and facts.prior_depth and facts.prior_normal
    ideal = capture_facts(Capture.load(smoke_capture(tmp_path / "i", frames=6, width=32, height=24, ideal=True)))
    assert not ideal.exposure_varies and ideal.poses_exact
