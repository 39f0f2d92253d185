"""CI's metric regression: the smoke sweep of every method (`ablations/smoke.toml`) against the
checked-in reference (`reports/reference/smoke.csv`; rewrite it with `lhgs regress --update`
when a change of numbers is intended). Exact: in the reproducible numerics every x86-64-v3
machine computes the same bits, so each seed's value must equal the reference's to its last
written digit, which also proves that a refactoring left the outputs as they were. The sweep runs
in two workers, so the reference also holds for runs that share the machine (the sweep's own
process gives the same bits: tests/sweep/test_sweep_run.py)."""

from __future__ import annotations

from pathlib import Path

from lhgs.cli import main
from tests.fixtures.train_scenes import cache_env, one_thread  # noqa: F401  (module-wide autouse fixtures)

ROOT = Path(__file__).resolve().parents[2]


def test_smoke_sweep_matches_the_reference(tmp_path):
    out = tmp_path / "smoke"
    assert main(["sweep", str(ROOT / "ablations" / "smoke.toml"), "--out", str(out), "--jobs", "2"]) == 0
    assert main(["regress", str(out), "--reference", str(ROOT / "reports" / "reference" / "smoke.csv"),
                 "--exact"]) == 0
