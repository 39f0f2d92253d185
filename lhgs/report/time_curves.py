"""Error against run time: test metrics of ``curve.csv`` files over training wall-clock seconds.

Every run appends (train_s, step, n_gaussians, psnr, ssim) to its ``curve.csv`` (training time
only, evaluation excluded); a peer scored by the same path writes the same columns. One panel
per scene, one line per method, time on the x axis.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from lhgs.eval.metrics.metric_table import METRICS

CURVE_COLUMNS = ("train_s", "step", "n_gaussians", "psnr", "ssim")


def read_curve(path: str | Path) -> pd.DataFrame:
    """A ``curve.csv`` as a frame; a missing column is an error naming the file and the column."""
    frame = pd.read_csv(path)
    missing = [c for c in CURVE_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: column {missing[0]!r} missing (a curve has {', '.join(CURVE_COLUMNS)})")
    return frame


def plot_error_vs_time(panels: dict[str, dict[str, pd.DataFrame]], out: str | Path, metric: str = "psnr",
                       columns: int = 3, also: tuple[str, ...] = ()) -> Path:
    """One figure at ``out`` (its suffix the format), and beside it in the ``also`` formats
    (e.g. ``("pdf",)``): a panel per scene (``panels`` scene -> method -> curve frame)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(columns, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (scene, curves) in zip(axes.flat, panels.items()):
        for method, frame in curves.items():
            ax.plot(frame["train_s"], frame[metric], marker=".", label=method)
        ax.set_title(scene)
        ax.set_xlabel("training time (s)")
        unit = METRICS[metric].unit
        ax.set_ylabel(f"test {METRICS[metric].label}" + (f" ({unit})" if unit else ""))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for path in (out, *(out.with_suffix("." + ext) for ext in also)):
        fig.savefig(path, dpi=120)
    plt.close(fig)
    return out
