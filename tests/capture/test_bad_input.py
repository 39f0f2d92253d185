"""Bad input to every command: the broken captures that `lhgs validate` rejects get the same one
line (file, key, value) and exit code 2 from `init`, `train` and `sweep`, with nothing written;
broken grid files, sweep indexes, results files and references get the same treatment from
`sweep`, `report` and `regress`."""

from __future__ import annotations

import json

import pytest

from lhgs.cli import EXIT_BAD_INPUT, main
from tests.capture.test_validate import CASES
from tests.fixtures.capture_factory import make_capture
from tests.fixtures.report_fixtures import make_sweep


def one_line(capsys, *needles: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("name,breaker,file,key,value", CASES, ids=[c[0] for c in CASES])
def test_every_capture_command_rejects_the_validate_corpus(tmp_path, capsys, name, breaker, file, key, value):
    capture = tmp_path / "capture"
    capture.mkdir()
    make_capture(capture)
    breaker(capture)
    out = tmp_path / "out"
    grid = tmp_path / "grid.toml"
    grid.write_text(f'[base]\nmethod = "3dgs"\n[[scene]]\ncapture = "{capture}"\n')
    commands = {
        "init": ["init", str(capture), "--out", str(out / "points.ply"), "--no-cache"],
        "train": ["train", str(capture), "--method", "3dgs", "--profile", "smoke", "--out", str(out / "run")],
        "sweep": ["sweep", str(grid), "--out", str(out / "sweep")],
    }
    for command, argv in commands.items():
        assert main(argv) == EXIT_BAD_INPUT, command
        one_line(capsys, file, key)
        assert not out.exists(), command  # nothing half-written


def test_broken_grid_files_exit_2_with_one_line(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    for text, needle in (('[base]\nmethod = "3dgs"\nbogus = 1\n[[scene]]\nroom = "playroom"\n', "bogus"),
                         ('[base]\nmethod = 3\n[[scene]]\nroom = "playroom"\n', "method"),
                         ('[base\n', "unreadable TOML")):
        grid.write_text(text)
        assert main(["sweep", str(grid), "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
        one_line(capsys, str(grid), needle)
    assert not (tmp_path / "o").exists()


def test_broken_run_folders_exit_2_with_one_line(tmp_path, capsys):
    sweep = make_sweep(tmp_path / "sweep")
    report = tmp_path / "report"
    index = sweep / "sweep.json"
    text = index.read_text()
    index.write_text(text[: len(text) // 2])  # an index cut in half
    assert main(["report", str(sweep), "--out", str(report)]) == EXIT_BAD_INPUT
    one_line(capsys, "sweep.json", "unreadable JSON")
    index.write_text(json.dumps({"rows": [{"label": "x"}]}))  # a row without its ids
    assert main(["report", str(sweep), "--out", str(report)]) == EXIT_BAD_INPUT
    one_line(capsys, "sweep.json", "rows[0]")
    assert not report.exists()
    index.write_text(text)
    results = sweep / "runs" / "bedroom" / "r1" / "results.json"
    from lhgs.run.rundir import RunDir

    half = results.read_text()[:40]
    results.write_text(half)  # cut in half, with a marker that names the cut file
    RunDir(results.parent).mark_complete()
    assert main(["regress", str(sweep), "--reference", str(tmp_path / "ref.csv")]) == EXIT_BAD_INPUT
    one_line(capsys, "results.json", "unreadable JSON")


def test_a_reference_without_a_column_exits_2(tmp_path, capsys):
    sweep = make_sweep(tmp_path / "sweep")
    ref = tmp_path / "ref.csv"
    ref.write_text("scene,label,value\nbedroom,3dgs,1\n")
    assert main(["regress", str(sweep), "--reference", str(ref)]) == EXIT_BAD_INPUT
    one_line(capsys, "ref.csv", "metric")
