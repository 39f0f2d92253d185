"""Executing a sweep's launched runs: in this process, in local worker processes, or as Ray
tasks. A task is plain data, so every executor runs the same function; a failed run is
reported (its folder holds FAILED.json and the traceback) and never stops the others."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Task:
    run_id: str
    capture: str  # capture folder
    method: str
    profile: str
    overrides: tuple[str, ...]
    out: str  # run folder
    extra_ids: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    run_id: str
    ok: bool
    wall_s: float
    error: str | None = None


def execute(task: Task) -> Outcome:
    """Train and evaluate one task's run into its folder."""
    from lhgs.train.config import load_train_config
    from lhgs.train.run import run

    start = time.perf_counter()
    try:
        cfg = load_train_config(task.method, task.profile, list(task.overrides))
        run(task.capture, cfg, task.out, list(task.overrides), live=False, extra_ids=task.extra_ids)
    except Exception as err:  # recorded by run() in the folder; the sweep goes on
        return Outcome(task.run_id, False, time.perf_counter() - start, f"{type(err).__name__}: {err}")
    return Outcome(task.run_id, True, time.perf_counter() - start)


def run_local(tasks: list[Task], jobs: int = 1, mode: str | None = None) -> Iterator[Outcome]:
    """One task after another in this process (``jobs`` = 1), or ``jobs`` worker processes.
    Tasks of another numerics ``mode`` than this process's run in workers started in that mode."""
    from lhgs import numerics

    mode = mode or numerics.active()
    if jobs <= 1 and mode == numerics.active():
        for task in tasks:
            yield execute(task)
        return
    import multiprocessing
    import sys

    cores = numerics.usable_cores()
    warning = oversubscription(jobs, cores, mode)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    with numerics.for_children(mode):
        # Each worker's compiled kernels get their share of the cores (their results do not
        # depend on it); a user's own LHGS_THREADS stands.
        os.environ.setdefault(numerics.ENV_THREADS, str(max(1, cores // jobs)))
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for future in as_completed([pool.submit(execute, t) for t in tasks]):
                yield future.result()


def oversubscription(jobs: int, cores: int, mode: str) -> str | None:
    """What to tell a user whose ``jobs`` workers need more threads than ``cores``: in the
    reproducible mode each run holds torch's fixed threads (numerics.TORCH_THREADS), and threads
    that outnumber the cores wait on each other in every parallel region (measured on two cores:
    a cpu run at 1 step/s with --jobs 2, 10 steps/s with --jobs 1)."""
    from lhgs import numerics

    needed = jobs * (numerics.TORCH_THREADS if mode == "reproducible" else 1)
    if needed <= cores:
        return None
    return (f"--jobs {jobs} runs {needed} torch threads on {cores} cores; they will wait on each other "
            f"(about ten times slower): use --jobs {max(1, cores // numerics.TORCH_THREADS)} here")


def run_ray(tasks: list[Task], address: str | None = None, cpus_per_run: int = 1, max_retries: int = 2,
            mode: str | None = None) -> Iterator[Outcome]:
    """Each task as a Ray task needing ``cpus_per_run`` CPUs; ``address`` None starts a local Ray.
    A task whose worker dies is retried up to ``max_retries`` times (its folder is redone). Workers
    compute in the numerics ``mode`` (default this process's)."""
    from lhgs import numerics, numerics_mkl

    try:
        import ray
    except ImportError:
        from lhgs.errors import ConfigError

        raise ConfigError("--executor", "ray", "ray is not installed (pip install 'lhgs[ray]')") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    env = {numerics.ENV_MODE: mode or numerics.active()}
    if numerics_mkl.applies(env[numerics.ENV_MODE]):
        # MKL's one code path (lhgs.numerics_mkl), at this host's path of the library: a node
        # without it there is refused the mode by the run's check, which names the fix.
        env["LD_PRELOAD"] = str(numerics_mkl.library())
    remote = ray.remote(num_cpus=cpus_per_run, max_retries=max_retries, runtime_env={"env_vars": env})(execute)
    pending = {remote.remote(t): t for t in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(done[0])
            try:
                yield ray.get(done[0])
            except Exception as err:  # the worker died more often than the retries allow
                yield Outcome(task.run_id, False, 0.0, f"{type(err).__name__}: {err}")
    finally:
        if started:
            ray.shutdown()
