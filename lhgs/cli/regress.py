"""`lhgs regress`: compare a runs folder's metrics with a stored reference."""

from __future__ import annotations

import argparse

HELP = "Check a sweep's metrics against a reference CSV (exit 1 listing what is out of tolerance)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", metavar="DIR", help="a sweep folder (with sweep.json) or any folder of run directories")
    parser.add_argument("--reference", required=True, metavar="CSV", help="reference (scene, label, metric, value)")
    parser.add_argument("--tol", default=None, help="absolute tolerances, e.g. psnr=0.3,ssim=0.01 (over the defaults)")
    parser.add_argument("--update", action="store_true", help="rewrite the reference from these runs")
    parser.add_argument("--metrics", default="psnr,ssim,psnr_ttr,ssim_ttr,n_gaussians",
                        help="metrics --update stores (default psnr,ssim,psnr_ttr,ssim_ttr,n_gaussians)")


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from lhgs.report.collect import collect
    from lhgs.report.regress import compare, parse_tol, read_reference, reference_of
    from lhgs.run.atomic import write_text_atomic

    rows = collect(args.runs)
    tol = parse_tol(args.tol)
    if args.update:
        bad = [f"{r.scene} | {r.label}: run {r.status}" for r in rows if r.status in ("missing", "failed")]
        if bad:
            print("not updated: some runs did not finish\n" + "\n".join(bad), file=sys.stderr)
            return 1
        Path(args.reference).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.reference, reference_of(rows, args.metrics.split(",")))
        print(f"reference written: {args.reference}")
        return 0
    problems = compare(rows, read_reference(args.reference), tol)
    if problems:
        print("scene | row | metric | reference | now\n" + "\n".join(problems))
        return 1
    print(f"regress: all {len(read_reference(args.reference))} reference values within tolerance")
    return 0
