"""`lhgs init`: compute (or load from the cache) one initialization of a capture, write its points
as PLY and a JSON report with its stats and, on captures with ground truth, its quality."""

from __future__ import annotations

import argparse

HELP = "Initialize a capture's points: a PLY file and a JSON report"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("capture", metavar="CAPTURE", help="capture folder (with transforms.json)")
    parser.add_argument("--init", default="plane_scaffold", metavar="NAME",
                        help="init registry entry (default plane_scaffold)")
    parser.add_argument("--config", default=None, metavar="TOML", help="fields of the init's config table (strict)")
    parser.add_argument("--out", default=None, metavar="PLY", help="write the points here (binary PLY)")
    parser.add_argument("--report", default=None, metavar="JSON", help="write stats and quality here")
    parser.add_argument("--cache-dir", default=None,
                        help="cache folder (default $LHGS_CACHE_DIR or CAPTURE/.lhgs_cache)")
    parser.add_argument("--no-cache", action="store_true", help="always compute, never read or write the cache")


def run(args: argparse.Namespace) -> int:
    import json
    import time
    import tomllib
    from pathlib import Path

    from lhgs.config import config_hash, from_dict, to_dict
    from lhgs.data.capture import Capture
    from lhgs.data.validate import validate_capture
    from lhgs.errors import ConfigError
    from lhgs.init.cache import load_or_run
    from lhgs.init.ply import write_ply
    from lhgs.init.quality import has_ground_truth, init_quality
    from lhgs.registry import get

    cls = get("init", args.init)
    table = {}
    if args.config:
        try:
            table = tomllib.loads(Path(args.config).read_text())
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise ConfigError(args.config, "<file>", f"unreadable TOML ({err})") from None
    config = from_dict(cls, table, source=args.config or "--config")
    validate_capture(args.capture)  # every file read once: a broken one fails before anything is written
    capture = Capture.load(args.capture)
    if args.no_cache:
        start = time.perf_counter()
        result, hit = config.run(capture), False
        result.stats.setdefault("time_s", time.perf_counter() - start)
    else:
        result, hit = load_or_run(capture, config, Path(args.cache_dir) if args.cache_dir else None)
    report = {"init": args.init, "config": to_dict(config), "config_hash": config_hash(config),
              "capture": str(capture.root), "cache_hit": hit, "stats": result.stats}
    if has_ground_truth(capture):
        report["quality"] = init_quality(capture, result).to_dict()
    if args.out:
        write_ply(args.out, result.points)
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(report, indent=1, default=float))
    summary = report.get("quality", {})
    # The gauge-fixed figures too where the init has them: a relative prior's scaffold is scored up to scale.
    shown = ("accuracy_median_m", "completeness_5cm", "accuracy_gauge_median_m", "completeness_gauge_5cm")
    print(f"{args.init}: {len(result.points)} points" + (" (cached)" if hit else "")
          + "".join(f", {k} {summary[k]:.4g}" for k in shown if summary.get(k) is not None))
    return 0
