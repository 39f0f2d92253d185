"""`lhgs validate DIR`: check a capture folder against the capture format and summarise it."""

from __future__ import annotations

import argparse

HELP = "Check capture folders against the capture format"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="capture folder(s) holding transforms.json")


def run(args: argparse.Namespace) -> int:
    from lhgs.data.validate import validate_capture

    for root in args.dirs:
        print("\n".join(validate_capture(root).lines()))
    return 0
