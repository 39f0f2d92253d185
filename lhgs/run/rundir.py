"""A run directory that describes itself: what ran, on what, how it went, and
whether it finished.

Layout under the run's folder::

    config.json        resolved config (loads back with ``lhgs.config.from_dict``)
    overrides.json     the command-line overrides that produced it, in order
    environment.json   git sha, versions, device (``lhgs.run.environment``)
    log.txt            free-text log lines
    steps.csv          one row per logged training step (header fixed by the first row)
    curve.csv          evaluation curve rows (header fixed by the first row)
    predictions/       rendered test views; predictions_ttr/ after test-time pose refinement
    gaussians.ply      the trained Gaussians (``lhgs.model.ply``)
    results.json       final results: atomic, never NaN
    DONE               written last: timestamp and the sha256 of results.json
    FAILED.json        step and error of a failed run, with traceback.txt

Whether a complete run is skipped or redone is the caller's policy; ``is_complete`` only
answers whether it is complete.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from lhgs.run.atomic import append_csv_row, find_non_finite, read_csv_header, write_json_atomic, write_text_atomic
from lhgs.run.environment import environment


def config_id(resolved: dict[str, Any]) -> str:
    """16 hex chars of the sha256 of ``resolved`` as canonical JSON (sorted keys, no spaces)."""
    bad = find_non_finite(resolved)
    if bad is not None:
        raise ValueError(f"config: {bad} is not finite; a config id needs plain JSON")
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


@dataclass(frozen=True)
class RunPaths:
    """Every file and folder of a run directory, by role."""

    root: Path
    config: Path
    overrides: Path
    environment: Path
    log: Path
    steps: Path
    curve: Path
    predictions: Path
    predictions_ttr: Path
    gaussians_ply: Path
    results: Path
    done: Path
    failed: Path
    traceback: Path

    @classmethod
    def under(cls, root: Path) -> RunPaths:
        return cls(
            root=root, config=root / "config.json", overrides=root / "overrides.json",
            environment=root / "environment.json", log=root / "log.txt", steps=root / "steps.csv",
            curve=root / "curve.csv", predictions=root / "predictions", predictions_ttr=root / "predictions_ttr",
            gaussians_ply=root / "gaussians.ply", results=root / "results.json", done=root / "DONE",
            failed=root / "FAILED.json", traceback=root / "traceback.txt",
        )


class RunDir:
    """Writer (and completion check) for one run's folder; see the module docstring."""

    def __init__(self, root: str | Path):
        self.paths = RunPaths.under(Path(root))
        # CSV headers, fixed by each file's first row (or read from a file a resumed run left).
        self._headers: dict[Path, list[str]] = {}

    @classmethod
    def create(cls, path: str | Path) -> RunDir:
        """Open ``path`` as a run directory, creating it and its parents if needed."""
        Path(path).mkdir(parents=True, exist_ok=True)
        return cls(path)

    @property
    def root(self) -> Path:
        return self.paths.root

    # State ---------------------------------------------------------------------------------
    def is_complete(self) -> bool:
        """True if DONE exists and names the sha256 of the results.json now on disk."""
        try:
            marker = json.loads(self.paths.done.read_text(encoding="utf-8"))
            return marker["results_sha256"] == _sha256(self.paths.results)
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def is_failed(self) -> bool:
        return self.paths.failed.exists()

    def start_attempt(self) -> None:
        """Clear what an earlier attempt in this folder appended (log, step log, curve) and its
        markers: every other file is rewritten whole by the new attempt, but appended rows of an
        interrupted one would otherwise stay in front of the new rows."""
        for path in (self.paths.log, self.paths.steps, self.paths.curve, self.paths.done, self.paths.failed,
                     self.paths.traceback):
            path.unlink(missing_ok=True)
        self._headers.clear()

    # Description of the run ----------------------------------------------------------------
    def write_config(self, resolved: dict[str, Any], overrides: list[str]) -> None:
        write_json_atomic(self.paths.config, resolved)
        write_json_atomic(self.paths.overrides, list(overrides))

    def write_environment(self, env: dict[str, Any] | None = None) -> dict[str, Any]:
        """Write ``env`` (default: this process's ``environment()``) and return it."""
        env = environment() if env is None else env
        write_json_atomic(self.paths.environment, env)
        return env

    # Logs ----------------------------------------------------------------------------------
    def log(self, line: str) -> None:
        with self.paths.log.open("a", encoding="utf-8") as fh:
            fh.write(line.rstrip("\n") + "\n")
            fh.flush()

    def step_log_row(self, row: dict[str, Any]) -> None:
        self._append(self.paths.steps, row)

    def curve_row(self, row: dict[str, Any]) -> None:
        self._append(self.paths.curve, row)

    def _append(self, path: Path, row: dict[str, Any]) -> None:
        header = self._headers.get(path) or read_csv_header(path) or list(row)
        append_csv_row(path, header, row)
        self._headers[path] = header

    # Outcome -------------------------------------------------------------------------------
    def write_results(self, results: dict[str, Any]) -> None:
        """Write results.json atomically; a NaN or infinity anywhere raises ValueError and
        leaves the previous file (if any) in place. A DONE marker from an earlier write is
        removed first, so DONE never vouches for results it did not hash."""
        self.paths.done.unlink(missing_ok=True)
        write_json_atomic(self.paths.results, results)

    def mark_complete(self) -> None:
        """Write DONE (timestamp and sha256 of results.json); call it after everything else.

        A FAILED.json and traceback.txt left by an earlier attempt are removed: the folder
        describes the run's final state.
        """
        if not self.paths.results.exists():
            raise FileNotFoundError(f"{self.paths.results}: write the results before marking the run complete")
        for stale in (self.paths.failed, self.paths.traceback):
            stale.unlink(missing_ok=True)
        marker = {"completed_utc": _utc_now(), "results_sha256": _sha256(self.paths.results)}
        write_json_atomic(self.paths.done, marker)

    def mark_failed(self, step: int | None, error: str, traceback: str) -> None:
        """Record where and why the run failed (FAILED.json, traceback.txt); removes DONE."""
        self.paths.done.unlink(missing_ok=True)
        write_text_atomic(self.paths.traceback, traceback)
        write_json_atomic(self.paths.failed, {"step": step, "error": error, "failed_utc": _utc_now()})


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
