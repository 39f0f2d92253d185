"""Error against run time from a report's rows: test PSNR over training wall-clock seconds, one
line per row label, a panel per scene and one averaged over scenes (PNG and PDF); and the time
each row takes to first reach fixed PSNR levels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from lhgs.report.collect import Row
from lhgs.report.time_curves import plot_error_vs_time, read_curve


def curves(rows: list[Row]) -> dict[str, dict[str, pd.DataFrame]]:
    """scene -> label -> curve of the run each row shows (rows without one left out)."""
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for r in rows:
        if r.curve is not None and r.curve.is_file():
            out.setdefault(r.scene, {})[r.label] = read_curve(r.curve)
    return out


def averaged(panels: dict[str, dict[str, pd.DataFrame]], metric: str = "psnr",
             points: int = 50) -> dict[str, pd.DataFrame]:
    """label -> the scenes' mean curve on a common time grid, up to the time every scene's run
    reached (a label missing on some scene is left out)."""
    labels = [lab for lab in dict.fromkeys(name for c in panels.values() for name in c)
              if all(lab in c for c in panels.values())]
    out = {}
    for label in labels:
        frames = [panels[s][label].dropna(subset=[metric]) for s in panels]
        end = min(float(f["train_s"].iloc[-1]) for f in frames)
        start = max(float(f["train_s"].iloc[0]) for f in frames)
        if not frames or end <= start:
            continue
        t = np.linspace(start, end, points)
        values = np.mean([np.interp(t, f["train_s"], f[metric]) for f in frames], axis=0)
        out[label] = pd.DataFrame({"train_s": t, metric: values})
    return out


def time_to_reach(frame: pd.DataFrame, level: float, metric: str = "psnr") -> float:
    """Training seconds at which ``metric`` first reaches ``level`` (linear between curve points;
    NaN if never)."""
    t, v = frame["train_s"].to_numpy(float), frame[metric].to_numpy(float)
    above = np.nonzero(v >= level)[0]
    if len(above) == 0:
        return float("nan")
    i = int(above[0])
    if i == 0 or v[i] == v[i - 1]:
        return float(t[i])
    return float(t[i - 1] + (level - v[i - 1]) * (t[i] - t[i - 1]) / (v[i] - v[i - 1]))


def time_to_levels(panels: dict[str, dict[str, pd.DataFrame]], levels: list[float]) -> pd.DataFrame:
    """Rows (labels) by PSNR levels: the mean over scenes of the seconds to reach each level (NaN
    where some scene's run never reaches it)."""
    labels = list(dict.fromkeys(name for c in panels.values() for name in c))
    table = pd.DataFrame(index=labels, columns=[f"{lv:g} dB" for lv in levels], dtype=float)
    for label in labels:
        for lv in levels:
            times = [time_to_reach(c[label], lv) if label in c else float("nan") for c in panels.values()]
            table.loc[label, f"{lv:g} dB"] = float(np.mean(times))
    return table


def default_levels(panels: dict[str, dict[str, pd.DataFrame]], metric: str = "psnr") -> list[float]:
    """Whole-dB levels from 4 dB under the lowest final value up to it: every row reaches some."""
    finals = [float(c[metric].dropna().iloc[-1]) for p in panels.values() for c in p.values()
              if c[metric].notna().any()]
    if not finals:
        return []
    top = np.floor(min(finals))
    return [float(top - d) for d in (4, 3, 2, 1, 0)]


def plot(panels: dict[str, dict[str, pd.DataFrame]], out_stem: Path, metric: str = "psnr") -> list[Path]:
    """``out_stem``.png and .pdf: a panel per scene and a last one of the mean over scenes."""
    shown = dict(panels)
    mean = averaged(panels, metric)
    if len(panels) > 1 and mean:
        shown["mean over scenes"] = mean
    png = plot_error_vs_time(shown, out_stem.with_suffix(".png"), metric, also=("pdf",))
    return [png, png.with_suffix(".pdf")]
