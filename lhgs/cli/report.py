"""`lhgs report`: tables, LaTeX and error-against-time figures of a sweep (or any runs folder)."""

from __future__ import annotations

import argparse

HELP = "Write a study's tables (CSV, Markdown, LaTeX) and error-against-time figures from a runs folder"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", metavar="DIR", help="a sweep folder (with sweep.json) or any folder of run directories")
    parser.add_argument("--out", required=True, metavar="DIR", help="report folder, e.g. reports/<study>")
    parser.add_argument("--paper", default=None,
                        help="the paper table to set beside ours (default: the grid's `paper`)")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from lhgs.report.collect import collect
    from lhgs.report.write import write_report

    rows = collect(args.runs)
    index = Path(args.runs) / "sweep.json"
    meta = json.loads(index.read_text()) if index.is_file() else {}
    summary = write_report(rows, args.out, meta.get("study", Path(args.runs).name), args.paper or meta.get("paper"))
    print(summary.read_text().split("## Test PSNR before")[0], end="")
    print(f"report: {summary}")
    return 0
