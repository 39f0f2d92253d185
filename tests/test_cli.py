"""The `lhgs` command: every subcommand is listed with its one-line help."""

import subprocess
import sys

from lhgs.cli import COMMANDS, build_parser


def test_help_lists_every_subcommand_with_one_line():
    out = subprocess.run([sys.executable, "-m", "lhgs", "--help"], capture_output=True, text=True, check=True).stdout
    for name in COMMANDS:
        line = next(l for l in out.splitlines() if l.strip().startswith(name + " "))
        assert len(line.split(None, 1)[1]) > 10, line


def test_unknown_subcommand_is_a_usage_error(capsys):
    import pytest

    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["frobnicate"])
    assert info.value.code == 2
