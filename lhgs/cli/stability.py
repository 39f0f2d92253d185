"""`lhgs stability`: run the catalogue of stiff and extreme cases and write its table."""

from __future__ import annotations

import argparse

HELP = "Run the stiff- and extreme-case catalogue through the real code paths; write its table"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="reports/stability", metavar="DIR",
                        help="table folder (default reports/stability)")
    parser.add_argument("--only", default=None, metavar="TEXT", help="only the cases whose name contains TEXT")


def run(args: argparse.Namespace) -> int:
    from lhgs.stability.catalogue import run_catalogue, write_tables

    table = run_catalogue(args.only)
    path = write_tables(table, args.out)
    print(f"stability: {int(table['pass'].sum())} of {len(table)} cases pass -> {path}")
    return 0 if bool(table["pass"].all()) else 1
