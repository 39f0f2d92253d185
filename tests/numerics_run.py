"""One short LighthouseGS run for the numerics tests, callable in another process:

    python -m tests.numerics_run CAPTURE OUT

``import lhgs`` comes first, so the process's mode (``LHGS_NUMERICS``) pins torch before its import.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import lhgs  # noqa: F401  (first: the numerics pins)

# A short smoke run with every regularizer, pose and tone: 20 steps, a refine every 2 (densify and
# prune), no opacity reset (at 20 steps the paper's clock would reset every other step), 3 TTR steps.
OVERRIDES = ["steps=20", "init.target_points=3000", "backend.name=cpu", "eval.ttr_steps=3",
             "strategy.refine_every=3000", "strategy.reset_every=30000"]
# Every result must be equal bit for bit between two runs but these: times, memory, the cache.
NOT_COMPARED = ("train_s", "init_s", "compile_s", "eval_s", "ttr_s", "stage_s", "peak_mem_mb", "init_cache_hit")


def short_run(capture: str | Path, out: str | Path, overrides: tuple[str, ...] = ()) -> dict:
    """The compared metrics of the run, and the SHA-256 of its exported Gaussians."""
    import hashlib

    from lhgs.train.config import load_train_config
    from lhgs.train.run import run

    extra = list(OVERRIDES) + list(overrides)
    results = run(capture, load_train_config("lighthousegs", "smoke", extra), out, extra, live=False)
    shown = {k: v for k, v in results.items() if k not in NOT_COMPARED}
    shown["ply_sha256"] = hashlib.sha256((Path(out) / "gaussians.ply").read_bytes()).hexdigest()
    return shown


if __name__ == "__main__":
    print(json.dumps(short_run(sys.argv[1], sys.argv[2], tuple(sys.argv[3:]))))
