"""Tables of a report with pandas: the tidy table (one row per run, scene and metric) and, per
metric, a table of rows (grid order) by scenes with a mean column, each cell the mean over seeds
with its spread over seeds; reused cells and ranking marks are shown in Markdown."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pandas as pd

from lhgs.report.collect import METRICS, Row

if TYPE_CHECKING:
    from lhgs.report.ranking import Ranking

TIDY_COLUMNS = ("study", "row", "label", "scene", "seed", "run_id", "source_run_id", "status", "metric", "value")
REUSED_MARK = "*"  # a cell whose numbers come from a run with an equivalent config
MARKS = {"best": "**{}**", "second": "_{}_", "tied": "{}≈"}


@dataclass(frozen=True)
class Table:
    """One metric. ``mean`` and ``std``: rows (labels, grid order) by scenes (first-seen order) and
    ``mean``; a scene cell is the mean / sample std (ddof=1) over the row's seeds there, the mean
    column the mean over scenes of the cell means / the std over seeds of each seed's mean over
    scenes (NaN with one seed, or where a seed the row ran misses a scene). ``units``: rows by
    (scene, seed), one run's number each (NaN where none), what the ranking resamples."""

    mean: pd.DataFrame
    std: pd.DataFrame
    units: pd.DataFrame


def tidy(rows: list[Row]) -> pd.DataFrame:
    records = []
    for r in rows:
        for metric in METRICS:
            value = r.metrics.get(metric)
            records.append({"study": r.study, "row": r.row, "label": r.label, "scene": r.scene, "seed": r.seed,
                            "run_id": r.run_id, "source_run_id": r.source_run_id, "status": r.status,
                            "metric": metric, "value": _number(value)})
    return pd.DataFrame(records, columns=list(TIDY_COLUMNS))


def per_scene(frame: pd.DataFrame, metric: str) -> Table:
    """``metric``'s table of the tidy ``frame``; a scene cell averages the seeds that have a number."""
    part = frame[frame["metric"] == metric]
    labels = list(dict.fromkeys(part.sort_values("row", kind="stable")["label"]))
    scenes = list(dict.fromkeys(part["scene"]))
    grid = pd.MultiIndex.from_product([scenes, sorted(set(part["seed"]))], names=["scene", "seed"])
    units = part.groupby(["label", "scene", "seed"])["value"].mean().unstack(["scene", "seed"])
    units = units.reindex(index=labels, columns=grid)
    by_scene = units.T.groupby(level="scene", sort=False)
    mean = by_scene.mean().T.reindex(columns=scenes)
    std = by_scene.std(ddof=1).T.reindex(columns=scenes)
    mean["mean"] = mean.mean(axis=1, skipna=False)
    std["mean"] = [_spread_of_scene_means(values) for _, values in units.iterrows()]
    return Table(mean, std, units)


def _spread_of_scene_means(values: pd.Series) -> float:
    """Std over seeds of one row's per-seed mean over scenes; ``values`` by (scene, seed). Seeds
    the row never ran are left out; one that misses a scene makes it NaN (its mean is not
    comparable)."""
    by_seed = values.unstack("scene")
    by_seed = by_seed[by_seed.notna().any(axis=1)]
    return float(by_seed.mean(axis=1, skipna=False).std(ddof=1, skipna=False))


def reused_cells(frame: pd.DataFrame) -> set[tuple[str, str]]:
    """(label, scene) of the cells shown from another row's run."""
    part = frame[frame["status"] == "reused"]
    return set(zip(part["label"], part["scene"]))


def markdown(values: pd.DataFrame, digits: int = 2, reused: set[tuple[str, str]] = frozenset(),
             spread: pd.DataFrame | None = None, ranks: dict[str, Ranking] | None = None) -> str:
    """``values``: rows by columns; ``spread`` (same shape) follows as ``± s`` where it is a number;
    ``ranks``: column -> its ranking, whose marks wrap the cells (``**best**``, ``_second_``,
    ``tied≈``); cells in ``reused`` (row, column) end in ``*``."""
    header = ["", *values.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, row in values.iterrows():
        cells = []
        for column, v in row.items():
            text = _fmt(v, digits)
            s = float("nan") if spread is None else spread.loc[label, column]
            if _finite(v) and _finite(s):
                text += f" ± {s:.{digits}f}"
            ranking = (ranks or {}).get(column)
            if ranking is not None and label in ranking.marks:
                text = MARKS[ranking.marks[label]].format(text)
            cells.append(text + (REUSED_MARK if (label, column) in reused else ""))
        lines.append("| " + " | ".join([str(label), *cells]) + " |")
    return "\n".join(lines) + "\n"


def _fmt(value, digits: int) -> str:
    return f"{value:.{digits}f}" if _finite(value) else "-"


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _number(value):
    if isinstance(value, bool) or value is None:
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")
