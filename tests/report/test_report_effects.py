"""The effect of a grid axis (lhgs.report.effects): rows paired with their partner at the axis's
first value, a constant effect found exactly and called real, one that changes sign called not
real, and the section, the CSV and the sweep index's axes that feed them."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from lhgs.report.collect import collect
from lhgs.report.effects import ALL, axis_effects, pairs
from lhgs.report.tables import per_scene, tidy
from lhgs.report.write import write_report
from lhgs.run.rundir import RunDir

SCENES = ("bedroom", "studio")
# method -> psnr_ttr under the camera rule per scene and seed; the points rule adds EFFECT.
CAMERAS = {"3dgs": ((29.0, 29.4, 28.8), (27.0, 27.5, 27.2)),
           "lighthousegs": ((32.0, 32.3, 31.8), (30.0, 30.4, 29.9))}
EFFECT = {"3dgs": ((1.0, 1.0, 1.0), (1.0, 1.0, 1.0)),  # +1 dB on every run: real
          "lighthousegs": ((0.3, -0.3, 0.1), (-0.2, 0.2, 0.0))}  # changes sign: not real


def make_rule_sweep(root):
    rows, i = [], 0
    for scene_i, scene in enumerate(SCENES):
        for seed in range(3):
            for row, (method, rule) in enumerate((m, r) for m in CAMERAS for r in ("cameras", "points")):
                value = CAMERAS[method][scene_i][seed] + (EFFECT[method][scene_i][seed] if rule == "points" else 0)
                rid = f"r{i}"
                i += 1
                folder = root / "runs" / rid
                run = RunDir.create(folder)
                run.write_results({"ids": {"run_id": rid, "method": method, "scene": scene, "seed": seed},
                                   "psnr": value - 3, "psnr_ttr": value, "ssim": 0.9, "ssim_ttr": 0.9,
                                   "lpips": None, "lpips_ttr": None, "n_gaussians": 1000, "train_s": 60.0})
                run.mark_complete()
                rows.append({"row": row, "label": f"{method}, scene_scale_rule={rule}", "method": method,
                             "scene": scene, "seed": seed, "run_id": rid, "source_run_id": rid, "action": "launch",
                             "reasons": [], "folder": str(folder),
                             "axes": {"method": method, "scene_scale_rule": rule}})
    (root / "sweep.json").write_text(json.dumps({"study": "rules", "rows": rows, "paper": None}))
    return root


@pytest.fixture
def effects(tmp_path):
    rows = collect(make_rule_sweep(tmp_path))
    return axis_effects(pairs(rows), per_scene(tidy(rows), "psnr_ttr"))


def test_each_method_is_paired_with_itself_under_the_first_rule(effects):
    assert [(e.axis, e.level, e.baseline, e.rest) for e in effects] == [
        ("scene_scale_rule", "points", "cameras", "method=3dgs"),
        ("scene_scale_rule", "points", "cameras", "method=lighthousegs")]
    assert effects[0].partner == "3dgs, scene_scale_rule=cameras"
    assert list(effects[0].leads) == [*SCENES, ALL]


def test_a_constant_effect_is_exact_and_real(effects):
    for lead in effects[0].leads.values():
        assert lead.diff == pytest.approx(1.0) and lead.low == pytest.approx(1.0) and lead.excludes_zero
    assert effects[0].leads[ALL].n == 6


def test_an_effect_that_changes_sign_is_not_real(effects):
    lead = effects[1].leads[ALL]
    assert lead.diff == pytest.approx(sum(map(sum, EFFECT["lighthousegs"])) / 6)
    assert lead.low < 0 < lead.high and not lead.excludes_zero


def test_a_real_loss_counts_as_real_too(tmp_path):
    EFFECT_DOWN = {m: tuple(tuple(-v for v in s) for s in e) for m, e in EFFECT.items()}
    original = dict(EFFECT)
    EFFECT.update(EFFECT_DOWN)
    try:
        rows = collect(make_rule_sweep(tmp_path))
    finally:
        EFFECT.update(original)
    lead = axis_effects(pairs(rows), per_scene(tidy(rows), "psnr_ttr"))[0].leads[ALL]
    assert lead.diff == pytest.approx(-1.0) and lead.high < 0 and lead.excludes_zero


def test_the_report_has_the_section_and_the_csv(tmp_path):
    summary = write_report(collect(make_rule_sweep(tmp_path / "sweep")), tmp_path / "out", "rules")
    text = summary.read_text()
    assert "## Effect of each grid axis" in text
    assert "| method=3dgs | **+1.00 (+1.00 to +1.00)** |" in text
    frame = pd.read_csv(tmp_path / "out" / "effects.csv")
    row = frame[(frame.metric == "psnr") & (frame.rest == "method=3dgs") & (frame.column == ALL)].iloc[0]
    assert row["diff"] == pytest.approx(1.0) and bool(row["real"])


def test_an_index_without_axes_gives_no_section(tmp_path):
    root = make_rule_sweep(tmp_path / "sweep")
    index = json.loads((root / "sweep.json").read_text())
    for entry in index["rows"]:
        del entry["axes"]
    (root / "sweep.json").write_text(json.dumps(index))
    summary = write_report(collect(root), tmp_path / "out", "rules")
    assert "Effect of each grid axis" not in summary.read_text()
    assert not (tmp_path / "out" / "effects.csv").exists()
