"""``lhgs sweep``: expand a grid, plan it, do each scene's shared work once (synthesis, then the
inits its launched runs use, cached per capture), run what is not finished, and keep the index
``OUT/sweep.json`` (rows in file order with the run each one shows) that ``lhgs report`` reads.

Resuming: a row whose folder holds a complete run (DONE naming the results' hash) is skipped; a
partial or failed one is redone from the start. Nothing already finished is rewritten.

Runs and synthesized scenes live in a store (``OUT`` by default): sweeps given one ``--store``
share every run whose id they have in common (a study's baseline row is another's method row),
and each keeps its own index in its ``OUT``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from lhgs import numerics
from lhgs.errors import ConfigError
from lhgs.run.atomic import write_json_atomic
from lhgs.sweep.executor import Outcome, Task, run_local, run_ray
from lhgs.sweep.facts import facts_of
from lhgs.sweep.grid import Grid, load_grid
from lhgs.sweep.plan import PlannedRun, plan
from lhgs.sweep.scenes import materialize

INDEX = "sweep.json"


@dataclass
class SweepReport:
    planned: list[PlannedRun]
    outcomes: dict[str, Outcome] = field(default_factory=dict)
    setup_s: float = 0.0  # scenes and inits, before the first run

    def counts(self) -> dict[str, int]:
        launched = [p for p in self.planned if p.action == "launch"]
        return {
            "rows": len(self.planned),
            "reused": sum(p.action == "reuse" for p in self.planned),
            "skipped_done": sum(p.status == "done" for p in launched),
            "launched": sum(p.run_id in self.outcomes for p in launched),
            "failed": sum(not o.ok for o in self.outcomes.values()),
        }


def load_plan(grid_path: str | Path, store: str | Path) -> tuple[Grid, list[PlannedRun]]:
    grid = load_grid(grid_path)
    facts = {}
    for spec in grid.runs:
        if spec.scene.label not in facts:
            facts[spec.scene.label] = facts_of(spec.scene)
    return grid, plan(grid, facts, Path(store))


def describe(planned: list[PlannedRun]) -> str:
    """The dry run's table: what runs, what is skipped, what is reused and why."""
    lines = ["| scene | row | seed | action | run id | why |", "|---|---|---|---|---|---|"]
    for p in planned:
        if p.action == "reuse":
            action, why = "reuse", f"shows {p.source}: " + "; ".join(p.reasons)
        else:
            action, why = ("skip (done)", "finished earlier") if p.status == "done" else ("run", p.status)
        lines.append(f"| {p.spec.scene.label} | {p.spec.label} | {p.spec.seed} | {action} | {p.run_id} | {why} |")
    return "\n".join(lines) + "\n"


def run_sweep(grid_path: str | Path, out: str | Path, executor: str = "local", jobs: int = 1,
              address: str | None = None, progress: bool | None = None, store: str | Path | None = None) -> SweepReport:
    out = Path(out)
    store = Path(store) if store is not None else out
    grid, planned = load_plan(grid_path, store)
    mode = numerics_mode(grid, planned)
    out.mkdir(parents=True, exist_ok=True)
    _write_index(out, grid, planned, store)
    report = SweepReport(planned)
    todo = [p for p in planned if p.action == "launch" and p.status != "done"]
    start = time.perf_counter()
    # Inits are computed here only for runs in this process's mode; the others' workers compute theirs.
    tasks = [_task(grid, p, capture) for p, capture in _prepare(todo, store, warm=mode == numerics.active())]
    report.setup_s = time.perf_counter() - start
    outcomes = run_ray(tasks, address, mode=mode) if executor == "ray" else run_local(tasks, jobs, mode)
    for outcome in _shown(outcomes, tasks, progress):
        report.outcomes[outcome.run_id] = outcome
    return report


def numerics_mode(grid: Grid, planned: list[PlannedRun]) -> str:
    """The one numerics mode of a sweep's runs: a table never mixes the two modes' numbers."""
    modes = sorted({p.config.numerics for p in planned})
    if len(modes) > 1:
        raise ConfigError(str(grid.path), "numerics", f"the rows mix modes {' and '.join(modes)}: a sweep's table "
                                                      f"holds one mode's numbers (split the grid in two)")
    return modes[0] if modes else "reproducible"


def _prepare(todo: list[PlannedRun], store: Path, warm: bool = True) -> Iterator[tuple[PlannedRun, Path]]:
    """Each scene's capture (synthesized once) and the inits its runs use (cached), in scene order."""
    from lhgs.data.capture import Capture
    from lhgs.init.cache import load_or_run
    from lhgs.train.config import build_modules

    captures: dict[str, Path] = {}
    warmed: set[tuple[str, str]] = set()
    for p in todo:  # grid rows come scene by scene
        label = p.spec.scene.label
        if label not in captures:
            captures[label] = materialize(p.spec.scene, store / "scenes")
        init = build_modules(p.config).init
        key = (label, repr(init))
        if warm and key not in warmed:
            load_or_run(Capture.load(captures[label]), init)
            warmed.add(key)
        yield p, captures[label]


def _task(grid: Grid, p: PlannedRun, capture: Path) -> Task:
    s = p.spec
    ids = {"run_id": p.run_id, "label": s.label, "row": s.row, "scene": s.scene.label, "study": grid.name}
    return Task(p.run_id, str(capture), s.method, grid.profile, tuple(s.overrides) + (f"seed={s.seed}",),
                str(p.folder), ids)


def _shown(outcomes: Iterator[Outcome], tasks: list[Task], live: bool | None) -> Iterator[Outcome]:
    """Pass the outcomes through, with an overall bar (ETA from the runs done) and a line per run."""
    import sys

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    live = sys.stderr.isatty() if live is None else live
    bar = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), disable=not live)
    labels = {t.run_id: f"{t.extra_ids['label']} on {t.extra_ids['scene']}" for t in tasks}
    with bar:
        task = bar.add_task("sweep", total=len(tasks))
        for i, outcome in enumerate(outcomes, 1):
            state = "done" if outcome.ok else f"FAILED ({outcome.error})"
            print(f"[{i}/{len(tasks)}] {labels[outcome.run_id]}: {state} in {outcome.wall_s:.1f} s", flush=True)
            bar.advance(task)
            yield outcome


def _write_index(out: Path, grid: Grid, planned: list[PlannedRun], store: Path) -> None:
    write_json_atomic(out / INDEX, {"study": grid.name, "grid": str(grid.path), "profile": grid.profile,
                                    "paper": grid.paper, "store": str(store.resolve()),
                                    "rows": [p.row() for p in planned]})
