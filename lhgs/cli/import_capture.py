"""`lhgs import SRC --out DIR [--res WxH]`: a phone export as a canonical capture."""

from __future__ import annotations

import argparse

HELP = "Rewrite a phone export (NeRFCapture, nerfstudio-style) as a canonical capture"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="SRC", help="the export's folder (holding transforms.json); only read")
    parser.add_argument("--out", required=True, metavar="DIR", help="the new capture's folder")
    parser.add_argument("--res", default=None, metavar="WxH", help="image size of the copy (default: the source's)")


def run(args: argparse.Namespace) -> int:
    from lhgs.cli.synth import parse_size
    from lhgs.data.importer import import_capture
    from lhgs.data.validate import validate_capture

    size = None if args.res is None else parse_size("lhgs import", args.res)
    capture = import_capture(args.source, args.out, size)
    print("\n".join(validate_capture(capture.root).lines()))
    if capture.scene_info.get("import_deviations"):
        print("  (the source's deviations, now written canonically:)")
        print("\n".join(f"    - {line}" for line in capture.scene_info["import_deviations"]))
    return 0
