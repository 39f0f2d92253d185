"""Sweeps end to end on a tiny room: every row runs and is indexed, a finished run is skipped,
a partial one redone, a failed one recorded without stopping the others (and retried on the
next sweep), the dry run computes nothing, and the Ray executor runs the same tasks."""

from __future__ import annotations

import json

import pytest

from lhgs.cli import main
from lhgs.sweep.sweep import run_sweep
from tests.fixtures.sweep_scenes import digest, run_folders, tiny_grid
from tests.fixtures.train_scenes import cache_env, one_thread  # noqa: F401  (module-wide autouse fixtures)


def test_sweep_runs_every_row_and_resumes(tmp_path):
    grid = tiny_grid(tmp_path)
    out = tmp_path / "sweep"
    report = run_sweep(grid, out, progress=False)
    assert report.counts() == {"rows": 2, "reused": 0, "skipped_done": 0, "launched": 2, "failed": 0}
    index = json.loads((out / "sweep.json").read_text())
    assert [r["label"] for r in index["rows"]] == ["3dgs", "lighthousegs"]
    folders = run_folders(out)
    kept = digest(folders["3dgs"] / "results.json"), (folders["3dgs"] / "results.json").stat().st_mtime_ns
    (folders["lighthousegs"] / "DONE").unlink()  # an interrupted run: results without the marker
    again = run_sweep(grid, out, progress=False)
    assert again.counts()["skipped_done"] == 1 and again.counts()["launched"] == 1
    assert (digest(folders["3dgs"] / "results.json"), (folders["3dgs"] / "results.json").stat().st_mtime_ns) == kept
    assert (folders["lighthousegs"] / "DONE").is_file()
    assert run_sweep(grid, out, progress=False).counts()["launched"] == 0


def test_a_failed_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    # A Gaussian cap below the init's count: the second row stops at its first step.
    grid = tiny_grid(tmp_path, extra='''
        [[variant]]
        name = "plain"
        [[variant]]
        name = "capped"
        "limits.max_gaussians" = 10
    ''')
    out = tmp_path / "sweep"
    report = run_sweep(grid, out, progress=False)
    counts = report.counts()
    assert counts["launched"] == 4 and counts["failed"] == 2
    failed = [p for p in report.planned if not report.outcomes[p.run_id].ok]
    assert {p.spec.label.split(",")[0] for p in failed} == {"capped"}
    for p in failed:
        assert (p.folder / "FAILED.json").is_file() and (p.folder / "traceback.txt").is_file()
        assert "exceeds the limit 10" in report.outcomes[p.run_id].error
        assert not (p.folder / "DONE").exists()
    again = run_sweep(grid, out, progress=False)
    assert again.counts()["launched"] == 2 and again.counts()["skipped_done"] == 2  # only the failed rows rerun


def test_two_workers_give_the_runs_of_one_process_bit_for_bit(tmp_path):
    """Spawned workers (sharing the cores, waiting asleep under torch's threads) write the same
    Gaussians as the sweep's own process, and record that they shared the machine."""
    grid = tiny_grid(tmp_path)
    run_sweep(grid, tmp_path / "alone", progress=False)
    assert run_sweep(grid, tmp_path / "shared", jobs=2, progress=False).counts()["failed"] == 0
    alone, shared = run_folders(tmp_path / "alone"), run_folders(tmp_path / "shared")
    for method, folder in alone.items():
        assert digest(shared[method] / "gaussians.ply") == digest(folder / "gaussians.ply"), method
        concurrency = [json.loads((f / "environment.json").read_text())["concurrent_runs"]
                       for f in (folder, shared[method])]
        assert concurrency == [1, 2], method


def test_dry_run_plans_without_computing(tmp_path, capsys):
    grid = tiny_grid(tmp_path)
    out = tmp_path / "sweep"
    assert main(["sweep", str(grid), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert text.count("| run |") == 2 and not out.exists()


def test_ray_executor_on_a_local_cluster(tmp_path):
    ray = pytest.importorskip("ray")
    grid = tiny_grid(tmp_path)
    out = tmp_path / "sweep"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        report = run_sweep(grid, out, executor="ray", progress=False)
    finally:
        ray.shutdown()
    assert report.counts()["launched"] == 2 and report.counts()["failed"] == 0
    assert all((f / "DONE").is_file() for f in run_folders(out).values())
    # How many tasks Ray put on one machine is not known: recorded as such, never as alone.
    assert {json.loads((f / "environment.json").read_text())["concurrent_runs"]
            for f in run_folders(out).values()} == {None}


def test_sweeps_sharing_a_store_share_their_common_runs(tmp_path):
    store = tmp_path / "store"
    first = run_sweep(tiny_grid(tmp_path), tmp_path / "a", progress=False, store=store)
    assert first.counts()["launched"] == 2
    (tmp_path / "b").mkdir()
    second = run_sweep(tiny_grid(tmp_path / "b", methods=("3dgs",)), tmp_path / "b" / "out", progress=False,
                       store=store)
    assert second.counts() == {"rows": 1, "reused": 0, "skipped_done": 1, "launched": 0, "failed": 0}


def test_peak_memory_is_per_run_within_one_process():
    import numpy as np

    from lhgs.run.memory import peak_mb, reset_peak

    big = np.ones(40_000_000)  # 305 MiB
    high = peak_mb()
    del big
    reset_peak()
    assert peak_mb() < high - 200


TRAINING = '''
name = "backends"
profile = "smoke"
[base]
method = "3dgs"
steps = 100
"init.target_points" = 3000
"strategy.refine_every" = 1500
"strategy.reset_every" = 1000000
"strategy.max_gaussians" = 8000
"eval.ttr_steps" = 2
[grid]
"backend.name" = ["cpu", "torch"]
[[scene]]
room = "playroom"
priors = "good"
synth = { width = 48, height = 36, frames = 12, spp = 1 }
'''


def test_the_torch_backend_agrees_with_cpu_within_the_documented_tolerance(tmp_path):
    """One room trained to ~15 dB on each backend: metrics within 1 dB PSNR and 0.06 SSIM
    (decisions.md, Reproducibility: round-off gradients of either sign, which Adam's 1e-15 eps
    turns into full steps, move split children by ~1.5 mm, and densification compounds it;
    measured 0.62 dB and 0.046 here)."""
    from lhgs.report.collect import collect

    grid = tmp_path / "backends.toml"
    grid.write_text(TRAINING)
    run_sweep(grid, tmp_path / "out", progress=False)
    rows = {r.label: r.metrics for r in collect(tmp_path / "out")}
    cpu, torch_ = rows["backend.name=cpu"], rows["backend.name=torch"]
    assert cpu["psnr"] > 12.0  # it trained (black renders score ~7 dB)
    assert abs(cpu["psnr"] - torch_["psnr"]) < 1.0 and abs(cpu["ssim"] - torch_["ssim"]) < 0.06


def test_workers_that_outnumber_the_cores_are_named():
    from lhgs.sweep.executor import oversubscription

    assert oversubscription(1, 2) is None and oversubscription(2, 2) is None and oversubscription(8, 8) is None
    assert oversubscription(3, 2) == ("--jobs 3 starts more workers than the 2 cores: no sooner than --jobs 2, "
                                      "each run slower")


def test_workers_below_torchs_threads_wait_asleep():
    from lhgs import numerics
    from lhgs.sweep.executor import worker_env

    assert numerics.TORCH_THREADS == 2  # the cases below are read against two torch threads a run
    # A reproducible run on one core (two local workers on two cores, or a one-CPU Ray task),
    # under torch's two threads.
    assert worker_env(1, "reproducible") == {numerics.ENV_THREADS: "1", "OMP_WAIT_POLICY": "PASSIVE"}
    # A run with its two cores, or a native run (torch takes the kernels' share): spinning is faster.
    assert worker_env(2, "reproducible") == {numerics.ENV_THREADS: "2"}
    assert worker_env(1, "native") == {numerics.ENV_THREADS: "1"}


def test_local_workers_get_their_share_of_the_kernel_threads(monkeypatch, tmp_path):
    import concurrent.futures
    import os

    from lhgs import numerics
    from lhgs.run.environment import CONCURRENT_RUNS
    from lhgs.sweep import executor

    seen = []

    class InProcess:  # the pool's interface, run here, recording what a spawned worker would inherit
        def __init__(self, max_workers, mp_context):
            seen.append((max_workers, os.environ.get(numerics.ENV_THREADS), os.environ.get(numerics.ENV_MODE),
                         os.environ.get(CONCURRENT_RUNS), os.environ.get("OMP_WAIT_POLICY")))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, task):
            future = concurrent.futures.Future()
            future.set_result(fn(task))
            return future

    monkeypatch.setattr(executor, "ProcessPoolExecutor", InProcess)
    for name in (numerics.ENV_THREADS, CONCURRENT_RUNS, "OMP_WAIT_POLICY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(numerics, "usable_cores", lambda: 8)
    task = executor.Task("r0", str(tmp_path / "no_capture"), "3dgs", "smoke", (), str(tmp_path / "run"))
    outcomes = list(executor.run_local([task], jobs=2, mode=numerics.active()))
    assert not outcomes[0].ok and "transforms.json" in outcomes[0].error  # the task ran, and failed cleanly
    assert seen == [(2, "4", numerics.active(), "2", None)]  # four cores a run: torch's two threads spin
    assert numerics.ENV_THREADS not in os.environ and CONCURRENT_RUNS not in os.environ  # restored here
    monkeypatch.setenv(numerics.ENV_THREADS, "3")  # a user's own setting stands
    list(executor.run_local([task], jobs=2, mode=numerics.active()))
    assert seen[-1][1] == "3"
    monkeypatch.setattr(numerics, "usable_cores", lambda: 2)  # two runs on two cores
    monkeypatch.delenv(numerics.ENV_THREADS)
    list(executor.run_local([task], jobs=2, mode="reproducible"))
    assert seen[-1][1:] == ("1", "reproducible", "2", "PASSIVE")
    monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
    list(executor.run_local([task], jobs=2, mode="reproducible"))
    assert seen[-1][4] == "ACTIVE"
