"""`lhgs summary`: a Markdown table of the finished runs below a folder."""

from __future__ import annotations

import argparse

HELP = "Print (and optionally write) a per-scene Markdown table of the finished runs below a folder"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", metavar="DIR", help="folder holding run directories (searched recursively)")
    parser.add_argument("--out", default=None, metavar="MD", help="also write the table here")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from lhgs.eval.summary import collect, markdown
    from lhgs.run.atomic import write_text_atomic

    text = markdown(collect(args.runs))
    print(text, end="")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out, text)
    return 0
