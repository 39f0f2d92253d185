"""The ``lhgs`` command line. Each subcommand is a module here with ``HELP`` (one line),
``configure(parser)`` and ``run(args) -> exit code``; heavy imports stay inside ``run``
so that ``lhgs --help`` is instant."""

from __future__ import annotations

import argparse
import importlib
import sys

from lhgs.errors import LhgsError

# Subcommand name -> module; the order is the order of `lhgs --help`.
COMMANDS = {
    "synth": "lhgs.cli.synth",
    "validate": "lhgs.cli.validate",
    "import": "lhgs.cli.import_capture",
    "priors": "lhgs.cli.priors",
    "init": "lhgs.cli.init",
    "train": "lhgs.cli.train",
    "summary": "lhgs.cli.summary",
    "list": "lhgs.cli.list",
    "sweep": "lhgs.cli.sweep",
    "report": "lhgs.cli.report",
    "regress": "lhgs.cli.regress",
    "stability": "lhgs.cli.stability",
}

# Exit code for bad input (a capture or config that violates its format).
EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lhgs", description="LighthouseGS evaluation and ablation harness.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        cmd = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.configure(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The command ``argv`` (default: this process's own arguments, as the ``lhgs`` script runs it)."""
    from lhgs import numerics, numerics_mkl

    # `--set numerics=native` must reach torch before its first import: select it now, while only
    # argparse is loaded (a process that already computed keeps its mode; the run checks it).
    mode = numerics.mode_of_argv(sys.argv[1:] if argv is None else argv)
    if mode in numerics.MODES and "torch" not in sys.modules:
        numerics.select(mode)
    if argv is None:  # the process's own command line: it may start again with MKL's one code path
        numerics_mkl.restart_with_intel_path()
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except LhgsError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
