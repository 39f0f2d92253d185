"""`lhgs list`: every slot, every entry with its description and its fields' defaults."""

from __future__ import annotations

from lhgs.cli import main
from lhgs.registry import SLOTS, entries


def test_every_entry_is_listed_with_its_fields(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for slot in SLOTS:
        assert f"[{slot}]" in text
        for name in entries(slot):
            assert f"  {name}: " in text
    assert "      reset_every = 3000" in text and "      n_offsets = 10" in text
    assert "  anchor: The ``anchor`` strategy: Scaffold-GS's anchor growing and pruning" in text


def test_one_slot_and_an_unknown_slot(capsys):
    assert main(["list", "tone"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "[tone]"
    assert main(["list", "colour"]) == 2
    assert "unknown slot 'colour'" in capsys.readouterr().err
