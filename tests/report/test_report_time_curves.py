"""Error-against-time figures: curve files are checked column by column, and the figure has a
panel per scene with a line per method holding that method's points."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pandas as pd
import pytest

from lhgs.report.time_curves import plot_error_vs_time, read_curve

matplotlib.use("Agg")


def test_read_curve_names_the_missing_column(tmp_path: Path) -> None:
    path = tmp_path / "curve.csv"
    path.write_text("train_s,step,n_gaussians,ssim\n1.0,10,5,0.9\n")
    with pytest.raises(ValueError, match=r"curve.csv: column 'psnr' missing"):
        read_curve(path)


def test_one_panel_per_scene_one_line_per_method(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.pyplot as plt

    def frame(offset: float) -> pd.DataFrame:
        return pd.DataFrame({"train_s": [1.0, 2.0, 3.0], "step": [1, 2, 3], "n_gaussians": [5, 5, 5],
                             "psnr": [20.0 + offset, 21.0 + offset, 22.0 + offset], "ssim": [0.9] * 3})

    panels = {"a": {"m1": frame(0), "m2": frame(1)}, "b": {"m1": frame(2)}}
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig: figures.append(fig))
    out = plot_error_vs_time(panels, tmp_path / "fig.png", columns=3)
    assert out.stat().st_size > 0
    axes = [ax for ax in figures[0].axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["a", "b"]
    assert [len(ax.get_lines()) for ax in axes] == [2, 1]
    assert list(axes[0].get_lines()[1].get_ydata()) == [21.0, 22.0, 23.0]
