"""Reports from hand-made results files: the tidy table, per-scene tables with means and reused
marks (golden Markdown; one seed, so only the mean column is ranked), the paper-layout LaTeX
(golden, and compiled where a LaTeX engine is installed, with and without the spreads), error
against time, and metric regression passing and failing."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from lhgs.cli import main
from lhgs.errors import ConfigError
from lhgs.eval.metrics.metric_table import Metric
from lhgs.report.collect import collect
from lhgs.report.figures import time_to_reach
from lhgs.report.regress import compare, parse_tol, read_reference
from lhgs.report.write import write_report
from tests.fixtures.report_fixtures import make_seeded_sweep, make_sweep

GOLDEN = Path(__file__).parent / "golden"


def test_rows_follow_the_index_with_reused_and_missing_cells(tmp_path):
    rows = collect(make_sweep(tmp_path / "sweep"))
    status = {(r.label, r.scene): r.status for r in rows}
    assert status[("3dgs + tone", "studio")] == "reused" and status[("3dgs + tone", "bedroom")] == "missing"
    reused = next(r for r in rows if r.status == "reused")
    assert reused.metrics["psnr_ttr"] == 27.5 and reused.source_run_id == "r2"


def test_report_files_match_the_golden_ones(tmp_path):
    out = tmp_path / "report"
    write_report(collect(make_sweep(tmp_path / "sweep")), out, "demo")
    for name in ("psnr_ttr.md", "table.tex"):
        assert (out / name).read_text() == (GOLDEN / f"report_{name}").read_text(), name
    tidy = pd.read_csv(out / "tidy.csv")
    assert len(tidy) == 6 * len(tidy["metric"].unique())
    assert (out / "error_vs_time.png").stat().st_size > 0 and (out / "error_vs_time.pdf").stat().st_size > 0
    summary = (out / "summary.md").read_text()
    assert "![error against run time](error_vs_time.png)" in summary
    assert "- psnr_ttr: one seed: per-scene columns are not tested" in summary
    assert "- psnr_ttr, mean column: not tested (2 paired scene×seed pairs, fewer than 3)" in summary


def test_the_metric_table_drives_markdown_and_latex(tmp_path, monkeypatch):
    # One entry of lhgs.eval.metrics.metric_table changed: both writers follow its digits, and LaTeX its
    # label and direction (the header's arrow).
    from lhgs.eval.metrics import metric_table

    for metric in ("psnr", "psnr_ttr"):
        monkeypatch.setitem(metric_table.METRICS, metric, Metric(metric, "Peak", -1, 4, "dB"))
    out = tmp_path / "report"
    write_report(collect(make_sweep(tmp_path / "sweep")), out, "demo")
    golden_md = (GOLDEN / "report_psnr_ttr.md").read_text()
    md, tex = (out / "psnr_ttr.md").read_text(), (out / "table.tex").read_text()
    assert md != golden_md and re.search(r"\b\d+\.\d{4}\b", md) and not re.search(r"\b\d+\.\d{2}\b(?!\d)", md)
    assert "Peak$\\downarrow$" in tex and "PSNR$\\uparrow$" not in tex
    assert re.search(r"\d+\.\d{4}", tex)


def test_latex_compiles_in_a_minimal_document(tmp_path):
    out = tmp_path / "report"
    write_report(collect(make_sweep(tmp_path / "sweep")), out, "demo", paper="table1_synthetic")
    tex = (out / "table.tex").read_text()
    # Structure: booktabs rules once each, every body row as many cells as the header.
    assert tex.count("\\toprule") == tex.count("\\midrule") == tex.count("\\bottomrule") == 1
    body = tex.split("\\midrule")[1].split("\\bottomrule")[0].strip().splitlines()
    widths = {line.count("&") for line in body}
    # One seed on two scenes: too few paired units for any mark (lhgs.report.ranking.MIN_UNITS).
    assert widths == {9} and any("(paper)" in line for line in body) and "\\best{" not in tex
    engine = shutil.which("pdflatex")
    if engine is None:
        pytest.skip("no LaTeX engine installed: checked structurally only")
    seeded = tmp_path / "seeded"
    write_report(collect(make_seeded_sweep(tmp_path / "seeded_sweep")), seeded, "seeded")  # uses \pmstd and \tied
    tables = "".join(f"\\input{{{p}}}\n" for p in (out / "table.tex", seeded / "table.tex"))
    # As written, and camera-ready: \pmstd defined empty first hides every spread.
    for name, preamble in (("doc", ""), ("camera", "\\newcommand{\\pmstd}[1]{}\n")):
        doc = tmp_path / f"{name}.tex"
        doc.write_text(f"\\documentclass{{article}}\n\\usepackage{{booktabs}}\n{preamble}\\begin{{document}}\n"
                       f"{tables}\\end{{document}}\n")
        done = subprocess.run([engine, "-interaction=nonstopmode", "-halt-on-error", doc.name], cwd=tmp_path,
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stdout[-2000:]


def test_time_to_reach_interpolates_between_curve_points():
    frame = pd.DataFrame({"train_s": [10.0, 20.0, 30.0], "psnr": [20.0, 24.0, 25.0]})
    assert time_to_reach(frame, 22.0) == pytest.approx(15.0)
    assert time_to_reach(frame, 19.0) == 10.0 and pd.isna(time_to_reach(frame, 26.0))


def test_regress_passes_within_tolerance_and_fails_outside(tmp_path, capsys):
    sweep = make_sweep(tmp_path / "sweep")
    ref = tmp_path / "ref.csv"
    ref.write_text("scene,label,metric,value\nbedroom,3dgs,psnr_ttr,29.1\nstudio,lighthousegs,ssim_ttr,0.91\n")
    assert main(["regress", str(sweep), "--reference", str(ref)]) == 0
    ref.write_text("scene,label,metric,value\nbedroom,3dgs,psnr_ttr,28.0\nbedroom,3dgs + tone,psnr,20\n")
    assert main(["regress", str(sweep), "--reference", str(ref)]) == 1
    text = capsys.readouterr().out
    assert "bedroom | 3dgs | psnr_ttr | reference 28.0 | now 29.0" in text and "now: run missing" in text
    problems = compare(collect(sweep), read_reference(ref), parse_tol("psnr_ttr=1.5"))
    assert len(problems) == 1  # the looser tolerance passes the PSNR; the missing run still fails


def test_regress_update_writes_a_reference_that_then_passes(tmp_path):
    sweep = tmp_path / "sweep"
    make_sweep(sweep)
    shutil.rmtree(sweep / "runs" / "bedroom" / "r6", ignore_errors=True)
    index = sweep / "sweep.json"
    index.write_text(index.read_text().replace('"source_run_id": "r6"', '"source_run_id": "r1"'))
    ref = tmp_path / "ref" / "smoke.csv"
    assert main(["regress", str(sweep), "--reference", str(ref), "--update"]) == 0
    assert main(["regress", str(sweep), "--reference", str(ref)]) == 0


def test_a_reference_without_a_column_is_an_error_naming_it(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text("scene,label,value\nbedroom,3dgs,1\n")
    with pytest.raises(ConfigError) as err:
        read_reference(ref)
    assert err.value.key == "metric" and str(ref) in str(err.value)


def test_summary_prints_the_reports_own_tables(tmp_path, capsys):
    sweep = make_sweep(tmp_path / "sweep")
    write_report(collect(sweep), tmp_path / "report", "demo")
    assert main(["summary", str(sweep), "--out", str(tmp_path / "summary.md")]) == 0
    printed = capsys.readouterr().out
    for metric in ("psnr_ttr", "train_s"):
        assert (tmp_path / "report" / f"{metric}.md").read_text() in printed
    assert (tmp_path / "summary.md").read_text() == printed
    (tmp_path / "empty").mkdir()
    assert main(["summary", str(tmp_path / "empty")]) == 0
    assert capsys.readouterr().out == "(no finished runs)\n"


def test_the_priors_sources_reach_the_summary(tmp_path):
    sources = {"depth": "lidar (sensor depth)", "normal": "from_depth (plane fits)"}
    rows = collect(make_sweep(tmp_path / "sweep", {"bedroom": sources}))
    assert {r.scene: r.prior_sources for r in rows if r.prior_sources} == {"bedroom": sources}
    summary = write_report(rows, tmp_path / "report", "demo").read_text()
    assert "## Priors\n\n- bedroom: depth from lidar (sensor depth); normal from from_depth (plane fits)\n" in summary
    # Runs that recorded none (the built-in generator's captures) add no section.
    assert "## Priors" not in write_report(collect(make_sweep(tmp_path / "plain")), tmp_path / "r2", "demo").read_text()


def test_seconds_of_runs_that_shared_the_machine_are_qualified(tmp_path):
    root = make_sweep(tmp_path / "sweep")
    alone = write_report(collect(root), tmp_path / "alone", "demo").read_text()
    assert "shared the machine" not in alone  # no environment.json: nothing is claimed
    for rid, runs in (("r1", 2), ("r3", 2), ("r4", 1)):
        scene = "bedroom" if rid in ("r1", "r3") else "studio"
        (root / "runs" / scene / rid / "environment.json").write_text(json.dumps({"concurrent_runs": runs}))
    rows = collect(root)
    assert {r.run_id: r.concurrent_runs for r in rows if r.status == "done"} == {"r1": 2, "r2": None, "r3": 2, "r4": 1}
    summary = write_report(rows, tmp_path / "shared", "demo").read_text()
    assert "2 of 5 runs shared the machine with other runs of their sweep (up to 2 at once" in summary
