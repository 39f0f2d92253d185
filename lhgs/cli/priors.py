"""`lhgs priors CAPTURE [--depth ...] [--normal ...] [--weights DIR] [--overwrite]`."""

from __future__ import annotations

import argparse

HELP = "Make depth and normal priors for a capture that has none (Depth Anything V2, LiDAR, plane fits)"


def configure(parser: argparse.ArgumentParser) -> None:
    from lhgs.priors.sources import DEPTH_SOURCES, NORMAL_SOURCES

    parser.add_argument("capture", metavar="CAPTURE", help="the capture's folder (holding transforms.json)")
    parser.add_argument("--depth", default="none", choices=DEPTH_SOURCES,
                        help="depth prior: Depth Anything V2 from --weights, the capture's LiDAR maps, or none "
                             "(keep the capture's own)")
    parser.add_argument("--normal", default="from_depth", choices=NORMAL_SOURCES,
                        help="normal prior: plane fits on the depth prior (no weights; the default), or none")
    parser.add_argument("--weights", default=None, metavar="DIR", help="local folder of the depth network's files")
    parser.add_argument("--overwrite", action="store_true", help="replace priors the capture already holds")
    parser.add_argument("--device", default="cpu", help="torch device of the depth network (cpu, cuda)")
    parser.add_argument("--batch-size", type=int, default=4, help="images per network call")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from lhgs.errors import ConfigError
    from lhgs.priors.add import PriorRequest, add_priors

    request = PriorRequest(args.depth, args.normal, None if args.weights is None else Path(args.weights),
                           args.overwrite, args.device, args.batch_size)
    try:
        request.validate()
    except ValueError as err:
        raise ConfigError("lhgs priors", "arguments", str(err)) from None
    written = add_priors(args.capture, request)
    for kind, source in written.sources.items():
        print(f"{kind} priors on {written.frames} frames from {source}")
    if not written.sources:
        print("nothing to make (--depth none --normal none)")
    return 0
