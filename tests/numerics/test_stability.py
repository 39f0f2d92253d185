"""The stability catalogue (`lhgs stability`): every case meets its defined outcome, and the
command writes its table (CI regenerates it; `reports/stability/` holds the latest)."""

from __future__ import annotations

import pandas as pd
import pytest

from lhgs.cli import main
from lhgs.stability import geometry_cases, render_cases
from lhgs.stability.capture_cases import Rooms
from lhgs.stability.capture_cases import cases as capture_cases
from tests.fixtures.train_scenes import cache_env, one_thread  # noqa: F401  (module-wide autouse fixtures)


@pytest.mark.parametrize("case", render_cases.cases() + geometry_cases.cases(), ids=lambda c: c.name)
def test_renderer_and_geometry_cases(case):
    seen = case.run()
    assert seen.passed, seen.observed


@pytest.fixture(scope="module")
def rooms():
    made = Rooms()
    yield made
    made.close()


@pytest.mark.parametrize("index", range(len(capture_cases(None))))
def test_capture_and_optimization_cases(rooms, index):
    case = capture_cases(rooms)[index]
    seen = case.run()
    assert seen.passed, f"{case.name}: {seen.observed}"


def test_the_command_writes_the_table(tmp_path):
    assert main(["stability", "--out", str(tmp_path), "--only", "depth fit"]) == 0
    table = pd.read_csv(tmp_path / "stability.csv")
    assert len(table) == 3 and table["pass"].all()
    assert (tmp_path / "stability.md").read_text().startswith("# Stability: 3 of 3 cases pass")
