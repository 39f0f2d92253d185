"""`lhgs list`: every registry slot and entry, its one-line description and its config fields."""

from __future__ import annotations

import argparse

HELP = "List every registry slot and entry with its description and config fields (defaults)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("slot", nargs="?", default=None, help="only this slot")


def run(args: argparse.Namespace) -> int:
    from lhgs.errors import ConfigError
    from lhgs.registry import SLOTS, describe_entries

    if args.slot is not None and args.slot not in SLOTS:
        raise ConfigError("lhgs list", "SLOT", f"unknown slot {args.slot!r} (known: {', '.join(SLOTS)})")
    for slot in SLOTS if args.slot is None else (args.slot,):
        print(f"[{slot}]")
        for name, doc, fields in describe_entries(slot):
            print(f"  {name}: {doc}")
            for field, default in fields:
                print(f"      {field} = {default}")
    return 0
