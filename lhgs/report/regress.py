"""Metric regression against a stored reference: a CSV of (scene, label, metric, value) rows.

Every reference row must have a finished run whose metric lies within its tolerance (absolute,
per metric); a missing or failed run is a failure too, never a pass.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import pandas as pd

from lhgs.errors import ConfigError
from lhgs.report.collect import Row
from lhgs.report.tables import tidy

REFERENCE_COLUMNS = ("scene", "label", "metric", "value")
# Absolute tolerances: run-to-run noise of the smoke profile is far below these (the cpu
# backend is deterministic), so they flag changes in behaviour, not noise.
DEFAULT_TOL = {"psnr": 0.3, "psnr_ttr": 0.3, "ssim": 0.01, "ssim_ttr": 0.01, "lpips": 0.01, "lpips_ttr": 0.01,
               "n_gaussians": 500.0}


def parse_tol(text: str | None) -> dict[str, float]:
    """``psnr=0.3,ssim=0.01`` on top of the defaults."""
    tol = dict(DEFAULT_TOL)
    for item in filter(None, (text or "").split(",")):
        key, sep, value = item.partition("=")
        try:
            tol[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise ConfigError("--tol", item, "expected metric=number")
    return tol


def read_reference(path: str | Path) -> pd.DataFrame:
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "<file>", f"unreadable CSV ({err})") from None
    missing = [c for c in REFERENCE_COLUMNS if c not in frame.columns]
    if missing:
        raise ConfigError(str(path), missing[0], f"column missing (a reference has {', '.join(REFERENCE_COLUMNS)})")
    return frame


def reference_of(rows: list[Row], metrics: list[str]) -> str:
    """The reference CSV text of ``rows`` for ``metrics`` (for --update)."""
    frame = tidy(rows)
    frame = frame[frame["metric"].isin(metrics)][list(REFERENCE_COLUMNS)]
    buf = io.StringIO()
    frame.to_csv(buf, index=False, float_format="%.6g")
    return buf.getvalue()


def compare(rows: list[Row], reference: pd.DataFrame, tol: dict[str, float]) -> list[str]:
    """Every (scene, label, metric, reference, now) outside tolerance, and every missing run."""
    now = {(r.scene, r.label): r for r in rows}
    problems = []
    for ref in reference.itertuples(index=False):
        row = now.get((str(ref.scene), str(ref.label)))
        if row is None or row.status in ("missing", "failed"):
            status = "no such row" if row is None else row.status
            problems.append(f"{ref.scene} | {ref.label} | {ref.metric} | reference {ref.value} | now: run {status}")
            continue
        value = row.metrics.get(ref.metric)
        limit = tol.get(ref.metric, 0.0)
        if value is None or not math.isfinite(float(value)) or abs(float(value) - float(ref.value)) > limit:
            problems.append(f"{ref.scene} | {ref.label} | {ref.metric} | reference {ref.value} | now {value} (tol {limit})")
    return problems
