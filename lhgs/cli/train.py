"""`lhgs train`: train one method on one capture and evaluate it, into a run directory."""

from __future__ import annotations

import argparse

HELP = "Train and evaluate a method on a capture, writing a self-describing run directory"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("capture", metavar="CAPTURE", help="capture folder (with transforms.json)")
    parser.add_argument("--method", required=True,
                        help="a method of configs/methods (lighthousegs, 3dgs) or a .toml path")
    parser.add_argument("--profile", default="cpu",
                        help="a profile of configs/profiles (smoke, cpu, paper) or a .toml path (default cpu)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field, e.g. --set backend.name=torch (repeatable)")
    parser.add_argument("--out", required=True, metavar="RUN", help="run directory to write")


def run(args: argparse.Namespace) -> int:
    from lhgs.train.config import load_train_config
    from lhgs.train.run import run as run_training

    cfg = load_train_config(args.method, args.profile, args.overrides)
    results = run_training(args.capture, cfg, args.out, args.overrides)
    shown = ("psnr", "ssim", "psnr_ttr", "ssim_ttr", "n_gaussians", "train_s")
    print(f"{cfg.method} on {results['ids']['scene']}: " + ", ".join(
        f"{k} {results[k]:.4g}" for k in shown if results.get(k) is not None) + f" -> {args.out}")
    return 0
