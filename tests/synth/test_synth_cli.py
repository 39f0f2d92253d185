"""`lhgs synth` through the CLI entry point."""

from __future__ import annotations

import pytest

import lhgs.cli as cli
from lhgs.data import Capture


def test_synth_writes_loadable_captures(tmp_path, capsys):
    assert cli.main(["synth", "bedroom", "playroom", "--out", str(tmp_path), "--res", "40x30", "--frames", "3",
                     "--seed", "7"]) == 0
    for name in ("bedroom", "playroom"):
        cap = Capture.load(tmp_path / name)
        assert len(cap) == 3 and cap.frames[0].intrinsics.width == 40 and cap.frames[0].intrinsics.height == 30
        assert cap.scene_info["seed"] == 7
    assert "wrote" in capsys.readouterr().out


def test_ideal_flag_and_config_file(tmp_path):
    toml = tmp_path / "synth.toml"
    toml.write_text("frames = 2\nwidth = 16\nheight = 12\n[drift]\ntranslation_m_per_s = 0.0\n")
    assert cli.main(["synth", "studio", "--out", str(tmp_path / "c"), "--config", str(toml)]) == 0
    cap = Capture.load(tmp_path / "c" / "studio")
    assert len(cap) == 2 and cap.scene_info["config"]["drift"]["translation_m_per_s"] == 0.0
    assert cli.main(["synth", "studio", "--out", str(tmp_path / "i"), "--ideal", "--res", "16x12", "--frames",
                     "2"]) == 0
    assert Capture.load(tmp_path / "i" / "studio").frames[1].exposure.gain == (1.0, 1.0, 1.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["synth", "attic", "--out", "X"], "unknown scene 'attic'"),
        (["synth", "bedroom", "--out", "X", "--res", "40by30"], "--res"),
        (["synth", "bedroom", "--out", "X", "--frames", "1"], "frames = 1"),
    ],
)
def test_bad_arguments_give_one_line_errors(tmp_path, capsys, argv, message):
    argv = [a if a != "X" else str(tmp_path) for a in argv]
    assert cli.main(argv) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_bad_config_key_names_file_and_key(tmp_path, capsys):
    toml = tmp_path / "bad.toml"
    toml.write_text("[exposure]\nstrenght = 0.5\n")
    assert cli.main(["synth", "bedroom", "--out", str(tmp_path), "--config", str(toml)]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(toml) in err and "exposure.strenght" in err


def test_all_writes_the_five_scenes(tmp_path):
    from lhgs.synth import SCENES

    assert cli.main(["synth", "all", "--out", str(tmp_path), "--res", "16x12", "--frames", "2"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(SCENES)
