"""`lhgs regress`: compare a runs folder's metrics with a stored reference."""

from __future__ import annotations

import argparse

HELP = "Check a sweep's metrics against a reference CSV (exit 1 listing what is out of tolerance)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", metavar="DIR", help="a sweep folder (with sweep.json) or any folder of run directories")
    parser.add_argument("--reference", required=True, metavar="CSV",
                        help="reference (scene, label, seed, metric, value), its environment beside it in X.env.json")
    parser.add_argument("--tol", default=None,
                        help="absolute tolerances, e.g. psnr=0.3,ssim=0.01, instead of those from the seeds' spread")
    parser.add_argument("--exact", action="store_true",
                        help="every seed's value must equal the reference's to its last written digit "
                             "(what the reproducible numerics promise on any x86-64-v3 machine)")
    parser.add_argument("--update", action="store_true", help="rewrite the reference and its sidecar from these runs")
    parser.add_argument("--metrics", default="psnr,ssim,psnr_ttr,ssim_ttr,n_gaussians",
                        help="metrics --update stores (default psnr,ssim,psnr_ttr,ssim_ttr,n_gaussians)")


def run(args: argparse.Namespace) -> int:
    import sys

    from lhgs.report.collect import collect
    from lhgs.report.regress import compare, environment_lines, parse_tol, read_reference, write_reference

    rows = collect(args.runs)
    tol = parse_tol(args.tol)
    if args.update:
        bad = [f"{r.scene} | {r.label} | seed {r.seed}: run {r.status}" for r in rows
               if r.status in ("missing", "failed")]
        if bad:
            print("not updated: some runs did not finish\n" + "\n".join(bad), file=sys.stderr)
            return 1
        sidecar = write_reference(args.reference, rows, args.metrics.split(","))
        print(f"reference written: {args.reference} (environment: {sidecar})")
        return 0
    reference = read_reference(args.reference)
    if args.exact and args.tol:
        print("error: --exact and --tol exclude each other", file=sys.stderr)
        return 2
    problems = compare(rows, reference, tol, exact=args.exact)
    if problems:
        print("\n".join(["scene | row | metric | reference | now | tolerance", *problems,
                         *environment_lines(args.reference, rows)]))
        return 1
    print(f"regress: all {len(reference)} reference values {'equal' if args.exact else 'within tolerance'}")
    return 0
