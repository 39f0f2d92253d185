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
    from lhgs.run.environment import CONCURRENT_RUNS

    mode = mode or numerics.active()
    if jobs <= 1 and mode == numerics.active():
        for task in tasks:
            yield execute(task)
        return
    import multiprocessing
    import sys

    cores = numerics.usable_cores()
    warning = oversubscription(jobs, cores)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    with numerics.for_children(mode):
        os.environ[CONCURRENT_RUNS] = str(jobs)  # recorded beside each run's seconds
        for name, value in worker_env(max(1, cores // jobs), mode).items():
            os.environ.setdefault(name, value)  # a user's own setting stands
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for future in as_completed([pool.submit(execute, t) for t in tasks]):
                yield future.result()


def worker_env(cores_per_run: int, mode: str) -> dict[str, str]:
    """The thread settings of a worker given ``cores_per_run`` cores, locally or on Ray. Its
    compiled kernels take its share of the cores (their results do not depend on it). In the
    reproducible mode torch holds its fixed threads (numerics.TORCH_THREADS) on any share.
    OpenMP's threads spin while they wait by default, and a spinning thread holds the core another
    run's thread needs (two such workers on two cores ran at a tenth of the speed of one), so they
    wait asleep instead: the bits are the same, since the thread count, not the wait, splits
    torch's reductions."""
    from lhgs import numerics

    env = {numerics.ENV_THREADS: str(cores_per_run)}
    if mode == "reproducible" and numerics.TORCH_THREADS > cores_per_run:
        env["OMP_WAIT_POLICY"] = "PASSIVE"
    return env


def oversubscription(jobs: int, cores: int) -> str | None:
    """What to tell a user who starts more workers than ``cores``: each run then waits for a core
    as often as it computes, so the sweep ends no sooner and every run's seconds grow."""
    if jobs <= cores:
        return None
    return f"--jobs {jobs} starts more workers than the {cores} cores: no sooner than --jobs {cores}, each run slower"


def run_ray(tasks: list[Task], address: str | None = None, cpus_per_run: int = 1, max_retries: int = 2,
            mode: str | None = None) -> Iterator[Outcome]:
    """Each task as a Ray task needing ``cpus_per_run`` CPUs; ``address`` None starts a local Ray.
    A task whose worker dies is retried up to ``max_retries`` times (its folder is redone). Workers
    compute in the numerics ``mode`` (default this process's)."""
    from lhgs import numerics, numerics_mkl
    from lhgs.run.environment import CONCURRENT_RUNS

    try:
        import ray
    except ImportError:
        from lhgs.errors import ConfigError

        raise ConfigError("--executor", "ray", "ray is not installed (pip install 'lhgs[ray]')") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    mode = mode or numerics.active()
    # Ray places tasks on its nodes as it sees fit: how many share a machine is not known here.
    env = {numerics.ENV_MODE: mode, CONCURRENT_RUNS: "unknown", **worker_env(cpus_per_run, mode)}
    if numerics_mkl.applies(mode):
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
