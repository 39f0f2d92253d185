"""Metric regression against a stored reference: a CSV of (scene, label, seed, metric, value) rows,
one per seed, and beside ``X.csv`` the numerics environment it was made under, ``X.env.json``.

Every reference seed must have a finished run (a missing or failed run is a failure, never a
pass), and the mean of the runs' values for each (scene, label, metric) must lie within tolerance
of the reference mean. A reference of several seeds sets its tolerance from its own spread; one of
a single seed falls back to DEFAULT_TOL. With ``exact``, every seed's value must equal the
reference's as the reference writes it (``VALUE_FORMAT``): the reproducible numerics promise the
same bits on every x86-64-v3 machine, so a check made in that mode needs no tolerance. A failure
names both environments: another CPU or numerics mode moves numbers as surely as a change of code.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lhgs.errors import ConfigError
from lhgs.report.collect import Row, read_json_or_none
from lhgs.report.tables import tidy
from lhgs.run.atomic import write_json_atomic, write_text_atomic

REFERENCE_COLUMNS = ("scene", "label", "seed", "metric", "value")
VALUE_FORMAT = "%.6g"  # how a reference writes its values: 6 significant digits
SEEDLESS_SEED = 0  # a reference written before the seed column: its runs were seed 0
# Absolute tolerances of a single-seed reference, which measures no noise: run-to-run noise of the
# smoke profile is far below these (the cpu backend is deterministic), so they flag changes in
# behaviour, not noise.
DEFAULT_TOL = {"psnr": 0.3, "psnr_ttr": 0.3, "ssim": 0.01, "ssim_ttr": 0.01, "lpips": 0.01, "lpips_ttr": 0.01,
               "n_gaussians": 500.0}
# The runs' mean and the reference mean are means of n_now and n_ref independent draws with the
# same spread σ, so their difference has standard deviation σ·sqrt(1/n_ref + 1/n_now); K of those
# is exceeded by noise alone about 0.3 % of the time (normal draws; more with σ from few seeds).
K_SIGMA = 3.0
# Floors under that tolerance: σ from a few seeds can come out near 0 (seeds that agree by chance,
# a metric the seed hardly moves) while another machine's rounding still moves the numbers, and
# differences this small mean nothing. Absolute floors are in the metric's unit (dB for PSNR);
# relative ones a fraction of the reference mean, for a count that scales with the scene.
ABS_FLOOR = {"psnr": 0.05, "psnr_ttr": 0.05, "ssim": 0.002, "ssim_ttr": 0.002, "lpips": 0.002, "lpips_ttr": 0.002}
REL_FLOOR = {"n_gaussians": 0.01}
# What of a run's environment.json decides its numbers: the ``numerics`` record, or in runs written
# before it, these entries.
LEGACY_NUMERICS = ("platform", "machine", "torch_version", "torch_threads", "cpu_count")
# The fields a failure shows of each environment; the rest (build names, flag hashes) appear only
# in the list of fields that differ, where their change is what matters.
SHOWN = ("mode", "isa", "cpu_model", "mkl_path", "torch_threads", "kernel_threads", *LEGACY_NUMERICS)


def parse_tol(text: str | None) -> dict[str, float]:
    """``psnr=0.3,ssim=0.01``: absolute tolerances that replace the computed ones of those metrics."""
    tol = {}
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
        frame = pd.read_csv(path, dtype={"scene": str, "label": str, "metric": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "<file>", f"unreadable CSV ({err})") from None
    missing = [c for c in REFERENCE_COLUMNS if c not in frame.columns and c != "seed"]
    if missing:
        raise ConfigError(str(path), missing[0], f"column missing (a reference has {', '.join(REFERENCE_COLUMNS)})")
    if "seed" not in frame.columns:
        frame["seed"] = SEEDLESS_SEED
    try:
        frame["seed"] = frame["seed"].astype(int)
    except (ValueError, TypeError):
        raise ConfigError(str(path), "seed", "expected a whole number in every row") from None
    frame["value"] = pd.to_numeric(frame["value"], errors="coerce")  # a non-number fails as NaN
    return frame


def write_reference(path: str | Path, rows: list[Row], metrics: list[str]) -> Path:
    """Write the reference of ``rows`` for ``metrics`` and its environment sidecar (returned)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, reference_of(rows, metrics))
    write_json_atomic(sidecar_path(path), {"environments": run_environments(rows)})
    return sidecar_path(path)


def reference_of(rows: list[Row], metrics: list[str]) -> str:
    """The reference CSV text of ``rows`` for ``metrics``; a metric a run did not report has none."""
    frame = tidy(rows)
    frame = frame[frame["metric"].isin(metrics) & frame["value"].notna()][list(REFERENCE_COLUMNS)]
    buf = io.StringIO()
    frame.to_csv(buf, index=False, float_format=VALUE_FORMAT)
    return buf.getvalue()


def compare(rows: list[Row], reference: pd.DataFrame, tol: dict[str, float], exact: bool = False) -> list[str]:
    """A line for every (scene, label, metric) whose runs' mean is outside tolerance of the reference
    mean (``exact``: any of whose seeds differs from the reference as written), or which lacks a
    finished run for a reference seed. ``tol``: the --tol overrides."""
    runs: dict[tuple[str, str], dict[int, Row]] = {}
    for r in rows:
        runs.setdefault((r.scene, r.label), {})[r.seed] = r
    problems = []
    for (scene, label, metric), part in reference.groupby(["scene", "label", "metric"], sort=False):
        seeds = runs.get((scene, label), {})
        ref = part["value"].tolist()
        head = f"{scene} | {label} | {metric} | reference {_values(ref)}"
        absent = [text for seed in part["seed"] if (text := _absent(seeds.get(seed), seed))]
        if absent:
            problems.append(f"{head} | now: {', '.join(absent)}")
            continue
        if exact:
            now = [_number(seeds[seed].metrics.get(metric)) for seed in part["seed"]]
            differ = [f"seed {seed}: {v:.6g} against {r:.6g}" for seed, v, r in zip(part["seed"], now, ref)
                      if not float(VALUE_FORMAT % v) == r]  # a NaN differs too
            if differ:
                problems.append(f"{head} | now differs: {'; '.join(differ)} | tol exact")
            continue
        now = [_number(r.metrics.get(metric)) for r in seeds.values() if not _absent(r, r.seed)]
        limit, rule = tolerance(metric, ref, len(now), tol)
        if not abs(np.mean(now) - np.mean(ref)) <= limit:  # a NaN fails too
            problems.append(f"{head} | now {_values(now)} | tol {rule}")
    return problems


def tolerance(metric: str, ref: list[float], n_now: int, tol: dict[str, float]) -> tuple[float, str]:
    """(tolerance, the rule that gave it, as a failure line states it)."""
    if metric in tol:
        return tol[metric], f"{tol[metric]:.3g} (--tol)"
    if len(ref) < 2:
        fixed = DEFAULT_TOL.get(metric, 0.0)
        return fixed, f"{fixed:.3g} (fixed, one seed)"
    sigma = float(np.std(ref, ddof=1))
    factor = math.sqrt(1 / len(ref) + 1 / n_now)
    noise = K_SIGMA * sigma * factor
    floor = max(ABS_FLOOR.get(metric, 0.0), REL_FLOOR.get(metric, 0.0) * abs(np.mean(ref)))
    if floor >= noise:
        return floor, f"{floor:.3g} (floor)"
    return noise, f"{noise:.3g} = {K_SIGMA:g}σ·{factor:.2f} over {len(ref)} seeds (σ {sigma:.3g})"


def sidecar_path(reference: str | Path) -> Path:
    """``X.env.json`` beside ``X.csv``."""
    return Path(reference).with_suffix(".env.json")


def run_environments(rows: list[Row]) -> list[dict[str, Any]]:
    """The distinct numerics environments of the rows' runs (usually one)."""
    found: list[dict[str, Any]] = []
    for r in rows:
        env = read_json_or_none(r.folder / "environment.json") if r.folder else None
        if env is not None:
            numerics = env.get("numerics")
            entry = numerics if isinstance(numerics, dict) else {k: env[k] for k in LEGACY_NUMERICS if k in env}
            if entry not in found:
                found.append(entry)
    return found


def environment_lines(reference: str | Path, rows: list[Row]) -> list[str]:
    """Where the reference and these runs were made, and which fields differ (for a failure)."""
    ref = (read_json_or_none(sidecar_path(reference)) or {}).get("environments") or []
    now = run_environments(rows)
    lines = [f"reference made under: {_describe(ref)}" if ref else "reference environment not recorded",
             f"these runs made under: {_describe(now)}" if now else "these runs' environment not recorded"]
    if ref and now:
        # Fields one side does not record (an older run) cannot be compared.
        keys = [k for k in dict.fromkeys(k for e in ref for k in e) if any(k in e for e in now)]
        differ = [k for k in keys if {repr(e.get(k)) for e in ref} != {repr(e.get(k)) for e in now}]
        lines.append(f"differs: {', '.join(differ)}" if differ else "differs: none of the recorded fields")
    return lines


def _absent(row: Row | None, seed: int) -> str | None:
    """Why ``seed`` has no numbers to compare, or None if it has."""
    if row is None:
        return f"no run for seed {seed}"
    return f"run {row.status} (seed {seed})" if row.status in ("missing", "failed") else None


def _values(values: list[float]) -> str:
    mean = str(round(float(np.mean(values)), 6))
    return mean if len(values) == 1 else f"{mean} (mean of {len(values)} seeds)"


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _describe(envs: list[dict[str, Any]]) -> str:
    return "; ".join(", ".join(f"{k}={v}" for k, v in e.items() if k in SHOWN) for e in envs)
