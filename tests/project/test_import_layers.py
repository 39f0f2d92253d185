"""The house's layers, read from the import statements of every module (function-level imports
included): the modules the trainer calls, and the evaluation, never import the trainer; the
interfaces between them import neither side; the renderer never reads a capture."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

LHGS = Path(__file__).resolve().parents[2] / "lhgs"

# package -> lhgs packages none of its modules may import
RULES = {
    **{pkg: ("lhgs.train",) for pkg in ("strategy", "pose", "tone", "regularizer", "model", "eval", "init")},
    "context": ("lhgs.train", "lhgs.strategy", "lhgs.pose", "lhgs.tone", "lhgs.regularizer", "lhgs.eval",
                "lhgs.init", "lhgs.sweep", "lhgs.report", "lhgs.cli"),
    "render": ("lhgs.data", "lhgs.train", "lhgs.eval", "lhgs.context"),
}


def imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_imports_are_read_from_every_form(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import lhgs.train.run\nfrom lhgs import train\n\n\ndef f():\n"
                     "    from lhgs.train.loop import train\n")
    assert {"lhgs.train.run", "lhgs.train", "lhgs.train.loop"} <= imported(probe)


@pytest.mark.parametrize("package", sorted(RULES))
def test_no_arrow_runs_up_the_layers(package):
    wrong = []
    for path in sorted((LHGS / package).rglob("*.py")):
        for name in imported(path):
            if any(name == banned or name.startswith(banned + ".") for banned in RULES[package]):
                wrong.append(f"{path.relative_to(LHGS.parent)} imports {name}")
    assert not wrong, "\n".join(wrong)
