"""Tables of a report with pandas: the tidy table (one row per run, scene and metric) and, per
metric, a table of rows (grid order) by scenes with a mean column; reused cells are marked."""

from __future__ import annotations

import math

import pandas as pd

from lhgs.report.collect import METRICS, Row

TIDY_COLUMNS = ("study", "row", "label", "scene", "seed", "run_id", "source_run_id", "status", "metric", "value")
REUSED_MARK = "*"  # a cell whose numbers come from a run with an equivalent config


def tidy(rows: list[Row]) -> pd.DataFrame:
    records = []
    for r in rows:
        for metric in METRICS:
            value = r.metrics.get(metric)
            records.append({"study": r.study, "row": r.row, "label": r.label, "scene": r.scene, "seed": r.seed,
                            "run_id": r.run_id, "source_run_id": r.source_run_id, "status": r.status,
                            "metric": metric, "value": _number(value)})
    return pd.DataFrame(records, columns=list(TIDY_COLUMNS))


def per_scene(frame: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Rows (labels, grid order) by scenes (first-seen order) of ``metric``, seeds averaged, and a
    mean column over scenes (NaN where a scene has no number)."""
    part = frame[frame["metric"] == metric]
    labels = list(dict.fromkeys(part.sort_values("row", kind="stable")["label"]))
    scenes = list(dict.fromkeys(part["scene"]))
    table = part.pivot_table(index="label", columns="scene", values="value", aggfunc="mean", dropna=False)
    table = table.reindex(index=labels, columns=scenes)
    table["mean"] = table.mean(axis=1, skipna=False)
    return table


def reused_cells(frame: pd.DataFrame) -> set[tuple[str, str]]:
    """(label, scene) of the cells shown from another row's run."""
    part = frame[frame["status"] == "reused"]
    return set(zip(part["label"], part["scene"]))


def markdown(table: pd.DataFrame, digits: int = 2, reused: set[tuple[str, str]] = frozenset()) -> str:
    header = ["", *table.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, values in table.iterrows():
        cells = [_fmt(v, digits) + (REUSED_MARK if (label, scene) in reused else "") for scene, v in values.items()]
        lines.append("| " + " | ".join([str(label), *cells]) + " |")
    return "\n".join(lines) + "\n"


def _fmt(value, digits: int) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _number(value):
    if isinstance(value, bool) or value is None:
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")
