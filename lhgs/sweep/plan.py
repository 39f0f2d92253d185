"""Planning a sweep: each row's resolved config and stable id, the duplicates, the runs that
need not be launched because every difference from another run is a no-op on their scene, and
what a previous attempt left on disk.

A module says whether it has any effect on a scene (``has_effect(facts)``; a loss term also has
none where the prior it reads is missing). Replacing every module without effect by its off
entry gives a row's *effective* config; rows with one effective config share one launch: the
row whose own config is already effective if there is one, else the first. The others reuse its
numbers and the table marks them (``reused_from``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lhgs.errors import ConfigError
from lhgs.run.rundir import RunDir, config_id
from lhgs.sweep.facts import SceneFacts
from lhgs.sweep.grid import Grid, RunSpec
from lhgs.train.config import TrainConfig, build_modules, load_train_config, resolved

# Labels, not behaviour: two rows that differ only in these compute the same thing.
LABEL_FIELDS = ("method", "profile")


@dataclass
class PlannedRun:
    spec: RunSpec
    config: TrainConfig
    run_id: str  # of the row's own resolved config and scene (stable across processes)
    effective_id: str  # of the config with every no-op module off, labels left out
    folder: Path
    action: str = "launch"  # launch | reuse
    source: str | None = None  # run_id whose numbers this row shows (itself when launched)
    reasons: list[str] = field(default_factory=list)  # why a reused row's differences are no-ops
    status: str = "new"  # new | done | partial | failed (what the folder holds now)
    already_effective: bool = False  # no module of its own config is a no-op on its scene

    def row(self) -> dict[str, Any]:
        """The sweep index's record of this row (``sweep.json``)."""
        s = self.spec
        return {"row": s.row, "label": s.label, "method": s.method, "scene": s.scene.label, "seed": s.seed,
                "run_id": self.run_id, "source_run_id": self.source, "action": self.action, "reasons": self.reasons,
                "folder": str(self.folder), "axes": dict(s.axes)}


def plan(grid: Grid, facts: dict[str, SceneFacts], store: Path) -> list[PlannedRun]:
    """Every row of ``grid`` planned, its run folder in ``store/runs``; ``facts`` by scene label.
    Rows keep file order, scene by scene."""
    planned: list[PlannedRun] = []
    by_effect: dict[str, PlannedRun] = {}
    for spec in grid.runs:
        cfg = row_config(grid, spec)
        scene = spec.scene.key()
        effective, reasons = effective_config(cfg, facts[spec.scene.label])
        run_id = config_id({"config": resolved(cfg, identity=True), "scene": scene})
        effective_id = config_id({"config": _unlabelled(resolved(effective, identity=True)), "scene": scene})
        planned.append(PlannedRun(spec, cfg, run_id, effective_id, store / "runs" / run_id,
                                  reasons=reasons, already_effective=not reasons))
    for p in planned:  # the launched row of each effective config
        current = by_effect.get(p.effective_id)
        if current is None or (p.already_effective and not current.already_effective):
            by_effect[p.effective_id] = p
    for p in planned:
        lead = by_effect[p.effective_id]
        if lead is p:
            p.action, p.source, p.reasons = "launch", p.run_id, []
        else:
            p.action, p.source = "reuse", lead.run_id
            if p.run_id == lead.run_id:
                p.reasons = [f"the same config as row {lead.spec.label!r}"]
            elif not p.reasons:
                p.reasons = [f"differs from row {lead.spec.label!r} only in labels ({', '.join(LABEL_FIELDS)}) "
                             "or loss terms of weight 0"]
        p.status = _status(p.folder)
    return planned


def row_config(grid: Grid, spec: RunSpec) -> TrainConfig:
    """The row's TrainConfig; a bad key is an error naming the grid file, the row and the key."""
    try:
        return load_train_config(spec.method, grid.profile, list(spec.overrides) + [f"seed={spec.seed}"])
    except ConfigError as err:
        raise ConfigError(f"{grid.path} (row {spec.label!r})", err.key, err.problem) from None


def effective_config(cfg: TrainConfig, facts: SceneFacts) -> tuple[TrainConfig, list[str]]:
    """``cfg`` with every module that has no effect on the scene switched off, and why."""
    mods = build_modules(cfg)
    changes: dict[str, Any] = {}
    reasons = []
    for slot in ("pose", "tone"):
        entry = getattr(mods, slot)
        check = getattr(entry, "has_effect", None)
        if check is not None and not check(facts):
            changes[slot] = {"name": "off"}
            reasons.append(f"{slot} {entry.registry_name}: {_why(slot, facts)}")
    terms = dict(cfg.regularizer)
    for name, term in mods.regularizers.items():
        needs = term.needs()
        missing = [p for p, need in (("depth", needs.prior_depth), ("normal", needs.prior_normal))
                   if need and not getattr(facts, f"prior_{p}")]
        check = getattr(term, "has_effect", None)
        if missing or not term.weight or (check is not None and not check(facts)):
            terms.pop(name)
            why = (f"the scene has no {' or '.join(missing)} prior" if missing
                   else "weight 0" if not term.weight else "no effect")
            if term.weight:  # a weight-0 term is off in every scene: not a difference to explain
                reasons.append(f"regularizer {name}: {why}")
    if len(terms) != len(cfg.regularizer):
        changes["regularizer"] = terms
    return (dataclasses.replace(cfg, **changes) if changes else cfg), reasons


def _why(slot: str, facts: SceneFacts) -> str:
    return {"pose": "the device poses are exact on this scene", "tone": "no exposure change on this scene"}[slot]


def _unlabelled(config: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in LABEL_FIELDS}


def _status(folder: Path) -> str:
    if not folder.exists():
        return "new"
    run = RunDir(folder)
    if run.is_complete():
        return "done"
    return "failed" if run.is_failed() else "partial"
