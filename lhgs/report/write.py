"""``lhgs report``: a study's tables and figures from its rows, into one folder.

    tidy.csv                       one row per run, scene and metric
    METRIC.csv                     rows (grid order) by scenes, with a mean column: means over seeds
    METRIC_std.csv                 the same layout: sample standard deviations over seeds (ddof=1;
                                   empty with one seed), the mean column's the std over seeds of
                                   each seed's mean over scenes
    METRIC.md                      both, as ``mean ± std``, with the ranking's marks
    table.tex                      the paper's layout, after test-time refinement (the paper's protocol)
    table_before_ttr.tex           the same before it
    error_vs_time.png / .pdf       test PSNR against training seconds, per scene and averaged
    time_to_psnr.csv / .md         seconds each row takes to first reach fixed PSNR levels
    effects.csv                    each grid axis's effect, row against its partner (``lhgs.report.effects``)
    summary.md                     links to all of them, figures embedded

Cells marked * show the numbers of another row's run, whose config is the same on that scene
once the modules without effect there are off (``lhgs.sweep.plan``). Best / second / tied marks
come from one ranking per table (``lhgs.report.ranking``), shared by the Markdown and the LaTeX.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pandas as pd

from lhgs.eval.metrics.metric_table import METRICS
from lhgs.report import figures
from lhgs.report.collect import Row, one_numerics_mode
from lhgs.report.effects import axis_effects, effects_frame, effects_markdown, pairs
from lhgs.report.findings import HEADLINE, findings
from lhgs.report.latex import paper_table
from lhgs.report.ranking import Ranking, rank_table
from lhgs.report.tables import Table, markdown, per_scene, reused_cells, tidy
from lhgs.run.atomic import write_text_atomic

TABLE_METRICS = tuple(m.id for m in METRICS.values() if m.tabled)
TITLES = {"psnr_ttr": "Test PSNR after test-time refinement", "psnr": "Test PSNR before refinement"}
PAPER_FILE = Path(__file__).resolve().parents[2] / "reports" / "paper" / "paper_tables.toml"


def write_report(rows: list[Row], out: str | Path, study: str, paper: str | None = None) -> Path:
    out = Path(out)
    mode = one_numerics_mode(rows, study)  # before anything is written
    out.mkdir(parents=True, exist_ok=True)
    frame = tidy(rows)
    write_text_atomic(out / "tidy.csv", frame.to_csv(index=False))
    reused = reused_cells(frame)
    tables, ranks, texts = metric_tables(frame, TABLE_METRICS, reused)
    for metric, table in tables.items():
        write_text_atomic(out / f"{metric}.csv", table.mean.to_csv())
        write_text_atomic(out / f"{metric}_std.csv", table.std.to_csv())
        write_text_atomic(out / f"{metric}.md", texts[metric])
    theirs = paper_numbers(paper)
    if theirs:  # the paper's rows of the methods this study has
        ours = set(tables["psnr"].mean.index)
        theirs = (theirs[0].loc[[label for label in theirs[0].index if label in ours]], theirs[1])
    caption = f"{study}: " + "{}" + (f"; paper: {theirs[1]}" if theirs else "")
    shown = ("psnr", "ssim", "lpips")
    for name, suffix, when in (("table.tex", "_ttr", "after test-time refinement"),
                               ("table_before_ttr.tex", "", "before test-time refinement")):
        tex = paper_table({m: tables[m + suffix] for m in shown}, {m: ranks[m + suffix] for m in shown},
                          caption.format(when), f"tab:{study}{suffix}",
                          theirs[0] if theirs and suffix else None, reused)
        write_text_atomic(out / name, tex)
    panels = figures.curves(rows)
    lines = [f"# {study}", "", f"{len(rows)} rows; " + _status_line(rows) + f"; numerics: {mode or 'not recorded'}", ""]
    if panels:
        figures.plot(panels, out / "error_vs_time")
        levels = figures.default_levels(panels)
        reach = figures.time_to_levels(panels, levels)
        reach_text = markdown(reach, 1)
        write_text_atomic(out / "time_to_psnr.csv", reach.to_csv())
        write_text_atomic(out / "time_to_psnr.md", reach_text)
    lines += [*(line for m in HEADLINE for line in (f"## {TITLES[m]} (dB)", "", texts[m])),
              "## Training seconds", "", texts["train_s"], *_sharing_lines(rows),
              "## Which leads are real", "", *findings(sorted(set(frame["seed"])), tables, ranks)]
    effect_lines = _effect_lines(rows, tables, out)
    lines += effect_lines + _prior_lines(rows)
    if reused:
        lines += ["Cells marked * show another row's run: the differences are no-ops on that scene "
                  "(the reasons are in `tidy.csv`'s source_run_id and the sweep's `sweep.json`).", ""]
    if panels:
        lines += ["## Error against run time", "", "![error against run time](error_vs_time.png)", "",
                  "Seconds of training to first reach each test PSNR (mean over scenes; - : some scene never does):",
                  "", reach_text]
    lines += ["## Files", "", "- `tidy.csv`; per metric `METRIC.csv`, `METRIC_std.csv` and `METRIC.md`: "
              + ", ".join(TABLE_METRICS),
              "- `table.tex` (after refinement) and `table_before_ttr.tex`: booktabs, `\\best` / `\\second` / "
              "`\\tied` / `\\pmstd` macros",
              "- `error_vs_time.png` / `.pdf`, `time_to_psnr.csv` / `.md`",
              *(["- `effects.csv`: each grid axis's effect on every metric"] if effect_lines else []),
              ""]
    write_text_atomic(out / "summary.md", "\n".join(lines))
    return out / "summary.md"


def _effect_lines(rows: list[Row], tables: dict[str, Table], out: Path) -> list[str]:
    """Each grid axis's effect: ``effects.csv`` for every metric, a section for the headline ones;
    nothing where the grid has no axis to pair rows by."""
    found = pairs(rows)
    if not found:
        return []
    effects = {m: axis_effects(found, table) for m, table in tables.items()}
    write_text_atomic(out / "effects.csv", pd.concat([effects_frame(e, m) for m, e in effects.items()],
                                                      ignore_index=True).to_csv(index=False))
    lines = ["## Effect of each grid axis", "",
             "Each row against the row with the axis's first value and every other axis the same, paired run by "
             "run: the mean difference over a scene's seeds and over all scene×seed pairs, and its 95 % "
             "bootstrap interval; **bold** where the interval excludes 0 (`effects.csv` has every metric).", ""]
    for metric in HEADLINE:
        spec = METRICS[metric]
        lines += [f"### {TITLES[metric]}", "", *effects_markdown(effects[metric], spec.unit, spec.digits)]
    return lines


def _sharing_lines(rows: list[Row]) -> list[str]:
    """A line where some runs shared the machine with others of their sweep (``--jobs``): their
    seconds are longer than alone, so only seconds of the same sharing compare."""
    shown = [r for r in rows if r.status in ("done", "reused")]
    shared = [r for r in shown if (r.concurrent_runs or 1) > 1]
    if not shared:
        return []
    most = max(r.concurrent_runs for r in shared)
    return [f"{len(shared)} of {len(shown)} runs shared the machine with other runs of their sweep (up to {most} at "
            "once, `--jobs`): their seconds are longer than alone, so compare seconds only between runs that shared "
            "it alike (`environment.json`'s concurrent_runs).", ""]


def _prior_lines(rows: list[Row]) -> list[str]:
    """The priors' sources of each scene whose runs recorded them (`lhgs priors`); none: no lines."""
    sources = {r.scene: r.prior_sources for r in rows if r.prior_sources}
    if not sources:
        return []
    return ["## Priors", "", *(f"- {scene}: " + "; ".join(f"{kind} from {src}" for kind, src in found.items())
                               for scene, found in sorted(sources.items())), ""]


def metric_tables(frame: pd.DataFrame, metrics: tuple[str, ...], reused: set[tuple[str, str]]
                  ) -> tuple[dict[str, Table], dict[str, dict[str, Ranking]], dict[str, str]]:
    """Per metric of the tidy ``frame``: its table, its ranking and its Markdown."""
    tables = {m: per_scene(frame, m) for m in metrics}
    ranks = {m: rank_table(table, m) for m, table in tables.items()}
    texts = {m: markdown(t.mean, METRICS[m].digits, reused, t.std, ranks[m]) for m, t in tables.items()}
    return tables, ranks, texts


def paper_numbers(key: str | None) -> tuple[pd.DataFrame, str] | None:
    """The paper's rows of table ``key`` (reports/paper/paper_tables.toml) by (scene, metric), and its
    caption; None without a key."""
    if not key:
        return None
    data = tomllib.loads(PAPER_FILE.read_text())
    if key not in data:
        from lhgs.errors import ConfigError

        raise ConfigError(str(PAPER_FILE), key, f"no such table (known: {', '.join(data)})")
    table = data[key]
    scene = table["scene"]
    records = {r["label"]: {(scene, m): r.get(m) for m in ("psnr", "ssim", "lpips")} for r in table["rows"]}
    frame = pd.DataFrame.from_dict(records, orient="index")
    frame.columns = pd.MultiIndex.from_tuples(frame.columns)
    return frame, table["caption"]


def _status_line(rows: list[Row]) -> str:
    counts: dict[str, int] = {}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    return ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
