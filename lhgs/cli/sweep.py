"""`lhgs sweep`: run a grid file's runs (resumable), locally or on Ray."""

from __future__ import annotations

import argparse

HELP = "Run the sweep of a grid file into a folder (resumable; --dry-run shows the plan)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("grid", metavar="GRID", help="grid file (.toml: base, grid, variants, scenes, seeds)")
    parser.add_argument("--out", required=True, metavar="DIR", help="sweep folder (runs, scenes, sweep.json)")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="where runs execute (default local)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="local worker processes (default 1: in this process); their runs give the same bits, "
                             "and each records how many shared the machine beside its seconds")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--store", default=None, metavar="DIR",
                        help="runs and scenes shared with other sweeps (default: OUT); "
                             "a run any of them finished is reused")
    parser.add_argument("--dry-run", action="store_true",
                        help="print what would run, what is reused and why; run nothing")


def run(args: argparse.Namespace) -> int:
    from lhgs.errors import ConfigError
    from lhgs.sweep.sweep import describe, load_plan, run_sweep

    if args.jobs < 1:
        raise ConfigError("lhgs sweep", "--jobs", f"{args.jobs}: must be >= 1")
    if args.dry_run:
        _, planned = load_plan(args.grid, args.store or args.out)
        print(describe(planned), end="")
        return 0
    report = run_sweep(args.grid, args.out, args.executor, args.jobs, args.address, store=args.store)
    counts = report.counts()
    print("sweep: " + ", ".join(f"{k} {v}" for k, v in counts.items()) + f" -> {args.out}")
    return 1 if counts["failed"] else 0
