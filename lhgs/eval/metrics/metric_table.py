"""Every metric a run reports and a table shows, described once: its label, which way is
better, the digits a table shows and its unit. Every report writer (Markdown, LaTeX, the
ranking and its findings) reads it from here."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    id: str  # the key in results.json
    label: str  # a table's header (LaTeX adds the arrow of ``better``)
    better: int | None  # +1 higher is better, -1 lower is better; None: no direction, so no marks
    digits: int  # decimals a table shows
    unit: str  # "" for a ratio or a count
    tabled: bool = True  # a per-metric table is written (otherwise only tidy.csv holds it)

    @property
    def latex(self) -> str:
        arrow = {1: "$\\uparrow$", -1: "$\\downarrow$"}.get(self.better, "")
        return self.label + arrow


def _after_ttr(metric: Metric) -> Metric:
    """The metric after test-time refinement (``lhgs.eval.protocol``'s second stage)."""
    return Metric(f"{metric.id}_ttr", metric.label, metric.better, metric.digits, metric.unit)


_IMAGE = (
    Metric("psnr", "PSNR", 1, 2, "dB"),  # to 0.01 dB, as the paper's tables
    Metric("ssim", "SSIM", 1, 3, ""),
    Metric("lpips", "LPIPS", -1, 3, ""),
)
# id -> Metric, in the order tables and tidy.csv list them
METRICS: dict[str, Metric] = {m.id: m for m in (
    *_IMAGE,
    *map(_after_ttr, _IMAGE),
    Metric("depth_abs_rel", "AbsRel", -1, 3, ""),
    # Counts whole and seconds to a tenth; no direction: a cost, not a quality, so no marks.
    Metric("n_gaussians", "Gaussians", None, 0, ""),
    Metric("train_s", "training", None, 1, "s"),
    Metric("eval_s", "evaluation", None, 1, "s", tabled=False),
    Metric("ttr_s", "test-time refinement", None, 1, "s", tabled=False),
    Metric("peak_mem_mb", "peak memory", None, 0, "MB"),
)}
