"""Spread over seeds and marks by paired bootstrap: ranking answers known by hand (a clear lead,
a tie, lower is better, too few units, a row without a number), the mean column's std by hand,
and a three-seed report (golden Markdown and LaTeX) with a real lead and a tie."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import pandas as pd
import pytest

from lhgs.eval.metrics.metric_table import METRICS
from lhgs.report.collect import Row, collect
from lhgs.report.ranking import compare, rank_column, rank_table
from lhgs.report.tables import per_scene, tidy
from lhgs.report.write import write_report
from tests.fixtures.report_fixtures import SEEDED, make_seeded_sweep

GOLDEN = Path(__file__).parent / "golden"


def column(**rows: list[float]) -> tuple[pd.Series, pd.DataFrame]:
    """The shown values (mean over units) and the rows-by-units frame of one column."""
    units = pd.DataFrame(rows).T
    return units.mean(axis=1, skipna=False), units


def test_a_constant_lead_on_every_unit_is_best():
    shown, units = column(a=[3.0, 4.0, 5.0, 6.0], b=[2.0, 3.0, 4.0, 5.0])
    ranking = rank_column(shown, units, +1)
    assert ranking.marks == {"a": "best"}  # two rows: no second
    lead = ranking.leads[0]
    assert (lead.first, lead.second, lead.diff, lead.low, lead.high, lead.n) == ("a", "b", 1.0, 1.0, 1.0, 4)


def test_differences_that_change_sign_are_a_tie():
    shown, units = column(a=[2.0, 1.0, 2.0, 1.0], b=[1.0, 2.0, 1.0, 2.0], c=[0.0, 0.0, 0.0, 0.0])
    ranking = rank_column(shown, units, +1)
    assert ranking.marks == {"a": "tied", "b": "tied"}  # c is clearly behind a: no mark
    assert ranking.leads[0].low < 0 < ranking.leads[0].high


def test_all_zero_differences_are_a_tie():
    shown, units = column(a=[1.0, 2.0, 3.0], b=[1.0, 2.0, 3.0])
    assert rank_column(shown, units, +1).marks == {"a": "tied", "b": "tied"}


def test_best_then_second_needs_both_leads_real():
    shown, units = column(a=[3.0, 3.1, 3.2], b=[2.0, 2.1, 2.2], c=[1.0, 1.1, 1.2])
    assert rank_column(shown, units, +1).marks == {"a": "best", "b": "second"}
    shown, units = column(a=[3.0, 3.1, 3.2], b=[2.0, 1.0, 2.2], c=[1.0, 2.1, 1.2])
    assert rank_column(shown, units, +1).marks == {"a": "best"}


def test_lower_is_better_for_lpips():
    shown, units = column(a=[0.30, 0.31, 0.32], b=[0.20, 0.21, 0.22])
    assert METRICS["lpips"].better == -1 and rank_column(shown, units, METRICS["lpips"].better).marks == {"b": "best"}


def test_one_unit_gives_no_marks():
    shown, units = column(a=[5.0], b=[1.0])
    ranking = rank_column(shown, units, +1)
    assert ranking.marks == {} and ranking.leads[0].n == 1 and not ranking.leads[0].tested


def test_units_missing_for_either_row_are_dropped_from_the_pair():
    units = pd.DataFrame({"a": [5.0, 5.0, math.nan], "b": [4.0, math.nan, 4.0]}).T
    assert compare(units, "a", "b", +1).n == 1


def test_a_row_without_a_number_takes_no_part():
    shown, units = column(a=[3.0, 3.1, 3.2], b=[2.0, 2.1, 2.2], c=[9.0, 9.0, math.nan])
    ranking = rank_column(shown, units, +1)
    assert ranking.marks == {"a": "best"} and all("c" not in (lead.first, lead.second) for lead in ranking.leads)


def test_the_bootstrap_is_reproducible():
    units = pd.DataFrame({"a": [1.0, 3.0, 2.5, 0.5], "b": [1.5, 2.0, 2.0, 1.0]}).T
    assert compare(units, "a", "b", +1) == compare(units, "a", "b", +1)


def run(label: str, scene: str, seed: int, psnr: float) -> Row:
    """A finished run of row ``x`` or ``y`` with only a PSNR."""
    return Row("s", {"x": 0, "y": 1}[label], label, scene, seed, f"{label}{scene}{seed}", "done",
               metrics={"psnr": psnr})


def test_spread_is_the_std_over_seeds_and_the_mean_columns_is_over_per_seed_means(tmp_path):
    table = per_scene(tidy(collect(make_seeded_sweep(tmp_path))), "psnr_ttr")
    bedroom, studio = SEEDED[("3dgs", "bedroom")], SEEDED[("3dgs", "studio")]
    assert table.std.loc["3dgs", "bedroom"] == pytest.approx(statistics.stdev(bedroom))
    per_seed = [(b + s) / 2 for b, s in zip(bedroom, studio)]
    assert table.std.loc["3dgs", "mean"] == pytest.approx(statistics.stdev(per_seed))  # 0.0764 dB
    assert table.mean.loc["3dgs", "mean"] == pytest.approx(statistics.mean(per_seed))


def test_the_mean_columns_spread_is_undefined_with_one_seed_or_a_seed_missing_a_scene():
    rows = [run("x", sc, seed, 20.0 + seed) for sc in ("p", "q") for seed in (0, 1, 2)]
    rows += [run("y", "p", seed, 20.0 + seed) for seed in (0, 1, 2)] + [run("y", "q", 0, 21.0), run("y", "q", 1, 22.0)]
    table = per_scene(tidy(rows), "psnr")
    assert table.std.loc["x", "mean"] == pytest.approx(1.0) and math.isnan(table.std.loc["y", "mean"])
    assert table.std.loc["y", "q"] == pytest.approx(statistics.stdev([21.0, 22.0]))
    one = per_scene(tidy([run("x", sc, 0, 20.0) for sc in ("p", "q")]), "psnr")
    assert one.std.isna().all().all()


def test_metrics_without_a_direction_get_no_marks():
    table = per_scene(tidy([run("x", "p", s, 1.0) for s in (0, 1)] + [run("y", "p", s, 2.0) for s in (0, 1)]), "psnr")
    assert rank_table(table, "train_s") == {} and set(rank_table(table, "psnr")) == {"p", "mean"}


def test_a_three_seed_report_matches_the_golden_files(tmp_path):
    out = tmp_path / "report"
    summary = write_report(collect(make_seeded_sweep(tmp_path / "sweep")), out, "seeded")
    for name in ("psnr_ttr.md", "table.tex"):
        assert (out / name).read_text() == (GOLDEN / f"report_seeded_{name}").read_text(), name
    std = pd.read_csv(out / "psnr_ttr_std.csv", index_col=0)
    assert std.loc["lighthousegs", "bedroom"] == pytest.approx(statistics.stdev(SEEDED[("lighthousegs", "bedroom")]))
    text = summary.read_text()
    assert "psnr_ttr, bedroom: lighthousegs leads scaffold_gs by 1.93 dB" in text
    assert "psnr_ttr, studio: tied: lighthousegs with 3dgs (interval -0.10 to 0.60 over 3 seeds)" in text
    assert "3 seeds: 0, 1, 2" in text and "over 6 scene×seed pairs" in text
