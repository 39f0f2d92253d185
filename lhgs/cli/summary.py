"""`lhgs summary`: the headline tables of `lhgs report` (the same collection, cells and marks),
printed for a quick look at a folder of runs, without writing a report."""

from __future__ import annotations

import argparse

HELP = "Print (and optionally write) the headline tables of `lhgs report` for the runs below a folder"
# The tables shown: the error after and before test-time refinement, and the time beside it.
SHOWN = ("psnr_ttr", "psnr", "ssim_ttr", "train_s")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", metavar="DIR", help="a sweep folder (with sweep.json) or any folder of run directories")
    parser.add_argument("--out", default=None, metavar="MD", help="also write the tables here")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from lhgs.eval.metrics.metric_table import METRICS
    from lhgs.report.collect import collect
    from lhgs.report.tables import reused_cells, tidy
    from lhgs.report.write import metric_tables
    from lhgs.run.atomic import write_text_atomic

    rows = collect(args.runs)
    if not rows:
        text = "(no finished runs)\n"
    else:
        frame = tidy(rows)
        _, _, texts = metric_tables(frame, SHOWN, reused_cells(frame))
        parts = []
        for m in SHOWN:
            unit = METRICS[m].unit
            parts += [f"## {m}" + (f" ({unit})" if unit else ""), "", texts[m]]
        text = "\n".join(parts)
    print(text, end="")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out, text)
    return 0
