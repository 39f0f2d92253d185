"""Crash-safe sweeps: a sweep killed with SIGKILL during a run and restarted leaves the finished
runs untouched, redoes the interrupted one and ends in the tables of an uninterrupted sweep; on
Ray, a worker killed in the middle of a run is replaced and its run retried."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lhgs.report.collect import collect
from lhgs.report.tables import per_scene, tidy
from tests.fixtures.sweep_scenes import digest, tiny_grid

METHODS = ("3dgs", "lighthousegs", "scaffold_gs")


def sweep_process(grid: Path, out: Path, *extra: str) -> subprocess.Popen:
    code = "import sys; from lhgs.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", code, "sweep", str(grid), "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)


def wait_for(condition, timeout_s: float = 300.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            raise TimeoutError("the sweep never reached the state the test waits for")
        time.sleep(0.02)


def started_not_done(out: Path) -> list[Path]:
    runs = out / "runs"
    return [d for d in runs.iterdir() if (d / "log.txt").is_file()
            and not (d / "DONE").exists()] if runs.is_dir() else []


def done(out: Path) -> list[Path]:
    return sorted((out / "runs").glob("*/DONE")) if (out / "runs").is_dir() else []


def metric_tables(out: Path) -> dict[str, pd.DataFrame]:
    frame = tidy(collect(out))
    return {m: per_scene(frame, m).mean for m in ("psnr", "ssim", "psnr_ttr", "ssim_ttr", "n_gaussians")}


def test_sigkill_during_a_run_then_restart(tmp_path):
    grid = tiny_grid(tmp_path, METHODS)
    out = tmp_path / "killed"
    proc = sweep_process(grid, out)
    wait_for(lambda: len(done(out)) == 1 and started_not_done(out))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = {p.parent: digest(p.parent / "results.json") for p in done(out)}
    interrupted = started_not_done(out)
    assert len(finished) == 1 and len(interrupted) == 1
    restart = sweep_process(grid, out)
    assert restart.wait() == 0, restart.stderr.read().decode()
    assert {p.parent: digest(p.parent / "results.json") for p in done(out) if p.parent in finished} == finished
    assert (interrupted[0] / "DONE").is_file() and len(done(out)) == len(METHODS)
    clean = tmp_path / "clean"
    assert sweep_process(grid, clean).wait() == 0
    for metric, table in metric_tables(clean).items():
        pd.testing.assert_frame_equal(metric_tables(out)[metric], table, obj=metric)


def test_a_killed_ray_worker_is_replaced_and_its_run_retried(tmp_path):
    pytest.importorskip("ray")
    grid = tiny_grid(tmp_path, METHODS)
    out = tmp_path / "ray"
    proc = sweep_process(grid, out, "--executor", "ray")
    wait_for(lambda: started_not_done(out))
    victim = started_not_done(out)[0]
    workers = subprocess.run(["pgrep", "-f", "ray::execute"], capture_output=True, text=True).stdout.split()
    assert workers, "no Ray worker is running a task"
    for pid in workers:
        os.kill(int(pid), signal.SIGKILL)
    assert proc.wait(timeout=600) == 0, proc.stderr.read().decode()
    assert len(done(out)) == len(METHODS) and (victim / "DONE").is_file()
