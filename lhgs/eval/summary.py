"""A per-scene table of finished runs: every ``results.json`` below a folder, grouped by the ids
stored inside it (never by parsing paths), one row per (scene, method), with run time beside
each error, and a mean row per method."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

COLUMNS = ("psnr", "psnr_ttr", "ssim", "ssim_ttr", "lpips_ttr", "pose_train_rot_deg_mean",
           "pose_train_trans_cm_mean", "n_gaussians", "train_s")


def collect(root: str | Path) -> pd.DataFrame:
    """One row per finished run (a DONE marker beside its results.json)."""
    rows = []
    for path in sorted(Path(root).rglob("results.json")):
        if not (path.parent / "DONE").exists():
            continue
        results = json.loads(path.read_text())
        ids = results["ids"]
        rows.append({"scene": ids["scene"], "method": ids["method"], "profile": ids["profile"],
                     **{k: results.get(k) for k in COLUMNS}})
    return pd.DataFrame(rows, columns=["scene", "method", "profile", *COLUMNS])


def markdown(table: pd.DataFrame) -> str:
    """Markdown of the per-scene rows and each method's mean over scenes."""
    if table.empty:
        return "(no finished runs)\n"
    means = table.groupby("method", sort=False)[list(COLUMNS)].mean(numeric_only=True).reset_index()
    means.insert(0, "scene", "mean")
    shown = pd.concat([table.drop(columns="profile"), means], ignore_index=True)
    header = list(shown.columns)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for _, row in shown.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in header) + " |")
    return "\n".join(lines) + "\n"


def _fmt(value) -> str:
    if value is None or (isinstance(value, float) and pd.isna(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)
