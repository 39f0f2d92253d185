"""The `lhgs` command: every subcommand is listed with its one-line help."""

import subprocess
import sys

from lhgs.cli import COMMANDS, build_parser


def test_help_lists_every_subcommand_with_one_line():
    out = subprocess.run([sys.executable, "-m", "lhgs", "--help"], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    for name in COMMANDS:
        # argparse puts the help of a name longer than its column on the next line
        i = next(i for i, line in enumerate(lines) if line.strip() == name or line.strip().startswith(name + " "))
        text = lines[i].strip()[len(name):].strip() or lines[i + 1].strip()
        assert len(text) > 10, lines[i]


def test_unknown_subcommand_is_a_usage_error(capsys):
    import pytest

    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["frobnicate"])
    assert info.value.code == 2
