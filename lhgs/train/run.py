"""One run, end to end: check the capture and the config, train (``lhgs.train.loop``), evaluate
(``lhgs.eval.protocol``), and leave a self-describing run directory (``lhgs.run.rundir``) whose
completion marker is written last."""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Any

from lhgs import numerics
from lhgs.data.capture import Capture
from lhgs.data.fingerprint import capture_digest
from lhgs.data.validate import validate_capture
from lhgs.eval.curve import CurveWriter
from lhgs.eval.protocol import evaluate
from lhgs.run.memory import reset_peak
from lhgs.run.rundir import RunDir, config_id
from lhgs.train.config import TrainConfig, resolved
from lhgs.train.guard import NonFiniteError
from lhgs.train.loop import train
from lhgs.train.progress import Progress


def run(capture_dir: str | Path, cfg: TrainConfig, out: str | Path, overrides: list[str] = (),
        live: bool | None = None, extra_ids: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train and evaluate ``cfg`` on the capture; returns the results written to ``out/results.json``.
    ``extra_ids`` join (and may replace) the ids: a sweep's run id, row label, scene name and study."""
    validate_capture(capture_dir)  # a broken capture fails here, before the run folder exists
    numerics.check(cfg.numerics)  # a process in the other mode fails here too
    numerics.apply_runtime()
    capture = Capture.load(capture_dir)
    reset_peak()
    rundir = RunDir.create(out)
    rundir.start_attempt()
    rundir.write_config(resolved(cfg), list(overrides))
    rundir.write_environment()
    identity = resolved(cfg, identity=True)
    ids = {
        "method": cfg.method, "profile": cfg.profile, "scene": capture.root.name, "seed": cfg.seed,
        "numerics": cfg.numerics,
        "config_hash": config_id(identity), "capture_digest": capture_digest(capture),
    }
    ids["run_id"] = config_id({"config": identity, "capture": ids["capture_digest"]})
    ids.update(extra_ids or {})
    progress = Progress(cfg.steps, cfg.log_every, sink=rundir.log, live=live)
    curve = CurveWriter(cfg.eval, cfg.steps, rundir)
    try:
        trained = train(capture, cfg, on_curve=curve, progress=progress)
        results = {"ids": ids, **evaluate(capture, cfg.eval, cfg.steps, trained, rundir, curve.seconds)}
    except NonFiniteError as err:
        rundir.mark_failed(err.step, str(err), traceback.format_exc())
        raise
    except BaseException as err:
        rundir.mark_failed(None, f"{type(err).__name__}: {err}", traceback.format_exc())
        raise
    finally:
        progress.close()
    rundir.write_results(results)
    rundir.mark_complete()
    return results
