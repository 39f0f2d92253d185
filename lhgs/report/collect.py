"""The rows of a report: every ``results.json`` below a folder, indexed by the ids stored inside
it (never by parsing paths), laid out by the sweep index (``sweep.json``: rows in grid order,
each with the run whose numbers it shows). Without an index, each finished run is one row
labelled by its method. A row whose run is missing or failed is kept, with that status.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lhgs.errors import ConfigError
from lhgs.eval.metrics.metric_table import METRICS as METRIC_TABLE

# Metrics every table reads (``lhgs.eval.metrics.metric_table``); a results file carries more.
METRICS = tuple(METRIC_TABLE)


@dataclass
class Row:
    study: str
    row: int  # grid order
    label: str
    scene: str
    seed: int
    run_id: str
    status: str  # done | reused | failed | missing
    source_run_id: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    curve: Path | None = None  # the shown run's curve.csv
    reasons: list[str] = field(default_factory=list)
    folder: Path | None = None  # the shown run's folder (its environment.json, for regress)
    numerics: str | None = None  # the shown run's numerics mode (None: a run from before modes were recorded)
    prior_sources: dict[str, str] = field(default_factory=dict)  # what made the capture's priors (`lhgs priors`)
    axes: dict[str, str] = field(default_factory=dict)  # the row's grid values (empty in an index without them)
    # How many runs shared the machine with the shown run, itself included (its environment.json;
    # None: not recorded). Its seconds grow with it.
    concurrent_runs: int | None = None


def collect(root: str | Path) -> list[Row]:
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(str(root), "<folder>", "not a folder of runs")
    index = root / "sweep.json"
    data = _read_json(index) if index.is_file() else {}
    runs = _finished_runs(Path(data.get("store", root)))
    if not index.is_file():
        return [Row("runs", i, r["ids"]["method"], r["ids"]["scene"], r["ids"].get("seed", 0), rid, "done", rid,
                    _metrics(r), folder / "curve.csv", folder=folder, numerics=r["ids"].get("numerics"),
                    prior_sources=r.get("prior_sources") or {}, concurrent_runs=_concurrent_runs(folder))
                for i, (rid, (r, folder)) in enumerate(sorted(runs.items()))]
    rows = []
    folders = {e.get("run_id"): e.get("folder") for e in data.get("rows", []) if isinstance(e, dict)}
    for i, entry in enumerate(data.get("rows", [])):
        try:
            rid, source = entry["run_id"], entry["source_run_id"]
            row = Row(data.get("study", root.name), int(entry["row"]), str(entry["label"]), str(entry["scene"]),
                      int(entry["seed"]), rid, "missing", source, reasons=list(entry.get("reasons", [])),
                      axes={str(k): str(v) for k, v in dict(entry.get("axes") or {}).items()})
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(str(index), f"rows[{i}]", f"malformed row ({type(err).__name__}: {err})") from None
        if source in runs:
            results, folder = runs[source]
            row.status = "reused" if source != rid else "done"
            row.metrics, row.curve, row.folder = _metrics(results), folder / "curve.csv", folder
            row.numerics = results["ids"].get("numerics")
            row.prior_sources = results.get("prior_sources") or {}
            row.concurrent_runs = _concurrent_runs(folder)
        elif (Path(folders.get(source) or entry.get("folder", "")) / "FAILED.json").is_file():
            row.status = "failed"
        rows.append(row)
    return rows


def one_numerics_mode(rows: list[Row], source: str) -> str | None:
    """The numerics mode all ``rows`` share (None if none is recorded); a mix is an error, since
    one mode's numbers hold on every machine and the other's on one only."""
    modes = sorted({r.numerics for r in rows if r.numerics is not None})
    if len(modes) > 1:
        raise ConfigError(source, "numerics", f"the runs mix modes {' and '.join(modes)}: report each mode apart")
    return modes[0] if modes else None


def _finished_runs(root: Path) -> dict[str, tuple[dict, Path]]:
    """run_id -> (results, folder) of every complete run below ``root``."""
    from lhgs.run.rundir import RunDir

    out = {}
    for path in sorted(root.rglob("results.json")):
        if not RunDir(path.parent).is_complete():
            continue
        results = _read_json(path)
        try:
            out[str(results["ids"]["run_id"])] = (results, path.parent)
        except (KeyError, TypeError):
            raise ConfigError(str(path), "ids.run_id", "missing: not a results file of this harness") from None
    return out


def _concurrent_runs(folder: Path) -> int | None:
    """The run's recorded sharing of the machine; None where its environment does not say."""
    value = (read_json_or_none(folder / "environment.json") or {}).get("concurrent_runs")
    return value if isinstance(value, int) else None


def read_json_or_none(path: Path) -> dict | None:
    """The object in ``path``, or None: an environment only qualifies numbers (their seconds, a
    regression's failure), so an unreadable one must not stand in the way of reporting them."""
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _metrics(results: dict) -> dict[str, Any]:
    return {k: results.get(k) for k in METRICS}


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(str(path), "<file>", f"unreadable JSON ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "<root>", "expected a JSON object")
    return data
