"""Run directories and the writes under them: atomic JSON that refuses NaN, CSV logs with a
fixed header, the environment record, and the DONE / FAILED markers."""

import csv
import hashlib
import json
import shutil
import subprocess

import pytest
import torch

from lhgs.run.atomic import append_csv_row, find_non_finite, write_json_atomic, write_text_atomic
from lhgs.run.environment import environment, git_state
from lhgs.run.rundir import RunDir, config_id


def read_rows(path):
    with path.open(newline="") as fh:
        return list(csv.reader(fh))


# atomic -------------------------------------------------------------------------------------
def test_find_non_finite_names_the_first_bad_key_path():
    assert find_non_finite({"a": 1.0, "b": [1, 2.5, {"c": "x"}]}) is None
    assert find_non_finite({"m": {"views": [{"psnr": 30.0}, {"psnr": float("nan")}]},
                            "z": float("inf")}) == "m.views[1].psnr"
    assert find_non_finite([0.0, float("-inf")]) == "[1]"
    assert find_non_finite(float("nan")) == "<root>"


def test_json_with_nan_raises_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "r.json"
    write_json_atomic(path, {"psnr": 30.0})
    with pytest.raises(ValueError, match=r"per_view\[0\]\.ssim"):
        write_json_atomic(path, {"psnr": 31.0, "per_view": [{"ssim": float("nan")}]})
    assert json.loads(path.read_text()) == {"psnr": 30.0}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_text_write_replaces_and_creates_parents(tmp_path):
    path = tmp_path / "a" / "b" / "t.txt"
    write_text_atomic(path, "one")
    write_text_atomic(path, "two")
    assert path.read_text() == "two" and [p.name for p in path.parent.iterdir()] == ["t.txt"]


def test_csv_header_written_once_and_checked(tmp_path):
    path = tmp_path / "s.csv"
    append_csv_row(path, ["step", "loss"], {"loss": 0.5, "step": 1})
    append_csv_row(path, ["step", "loss"], {"step": 2, "loss": 0.25})
    assert read_rows(path) == [["step", "loss"], ["1", "0.5"], ["2", "0.25"]]
    with pytest.raises(ValueError, match="header"):
        append_csv_row(path, ["loss", "step"], {"step": 3, "loss": 0.1})
    with pytest.raises(ValueError, match="missing \\['loss'\\]"):
        append_csv_row(path, ["step", "loss"], {"step": 3})
    assert len(read_rows(path)) == 3


# environment --------------------------------------------------------------------------------
def test_environment_is_json_and_names_versions():
    env = environment()
    json.dumps(env, allow_nan=False)
    assert env["python"].count(".") == 2 and env["torch_version"] and env["numpy_version"]
    assert env["device"] == (torch.cuda.get_device_name(0) if torch.cuda.is_available() else "cpu")
    assert environment("cpu")["device"] == "cpu"
    assert env["git_sha"] is None or len(env["git_sha"]) == 40


def test_environment_records_how_many_runs_share_the_machine(monkeypatch):
    from lhgs.run.environment import CONCURRENT_RUNS

    monkeypatch.delenv(CONCURRENT_RUNS, raising=False)
    assert environment()["concurrent_runs"] == 1  # a run alone
    monkeypatch.setenv(CONCURRENT_RUNS, "2")  # what a sweep's two local workers are told
    assert environment()["concurrent_runs"] == 2
    for bad in ("0", "two", ""):
        monkeypatch.setenv(CONCURRENT_RUNS, bad)
        assert environment()["concurrent_runs"] is None  # unknown, never a guess


def test_git_state_outside_a_checkout_is_none(tmp_path):
    assert git_state(tmp_path) == (None, None)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_state_reads_sha_and_dirty_flag(tmp_path):
    def git(*args):
        return subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t",
                               *args], check=True, capture_output=True, text=True).stdout.strip()

    git("init", "-q")
    (tmp_path / "f.txt").write_text("a")
    git("add", "f.txt")
    git("commit", "-q", "-m", "first")
    assert git_state(tmp_path) == (git("rev-parse", "HEAD"), False)
    (tmp_path / "f.txt").write_text("b")
    assert git_state(tmp_path)[1] is True
    (tmp_path / "sub").mkdir()
    assert git_state(tmp_path / "sub") == (None, None)  # inside the checkout but not its top


# run directory ------------------------------------------------------------------------------
def test_config_id_is_canonical():
    a = config_id({"x": 1, "y": {"b": 2.0, "a": [1, 2]}})
    assert a == config_id({"y": {"a": [1, 2], "b": 2.0}, "x": 1})
    assert a != config_id({"x": 1, "y": {"b": 2.5, "a": [1, 2]}})
    canonical = '{"x":1,"y":{"a":[1,2],"b":2.0}}'
    assert a == hashlib.sha256(canonical.encode()).hexdigest()[:16]


def test_config_overrides_environment_and_log(tmp_path):
    run = RunDir.create(tmp_path / "sweep" / "run0")
    run.write_config({"trainer": {"steps": 10}}, ["trainer.steps=10"])
    run.write_environment({"git_sha": None})
    run.log("started")
    run.log("step 1\n")
    assert json.loads(run.paths.config.read_text()) == {"trainer": {"steps": 10}}
    assert json.loads(run.paths.overrides.read_text()) == ["trainer.steps=10"]
    assert json.loads(run.paths.environment.read_text()) == {"git_sha": None}
    assert run.paths.log.read_text() == "started\nstep 1\n"
    assert run.paths.gaussians_ply.parent == run.root and run.paths.predictions_ttr.name == "predictions_ttr"


def test_nan_results_raise_and_leave_no_results_file(tmp_path):
    run = RunDir.create(tmp_path)
    with pytest.raises(ValueError, match="metrics.lpips"):
        run.write_results({"metrics": {"psnr": 25.0, "lpips": float("nan")}})
    assert not run.paths.results.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(FileNotFoundError):
        run.mark_complete()
    assert not run.is_complete()


def test_done_marker_holds_the_results_hash(tmp_path):
    run = RunDir.create(tmp_path)
    run.write_results({"psnr": 25.0})
    assert not run.is_complete()
    run.mark_complete()
    marker = json.loads(run.paths.done.read_text())
    assert marker["results_sha256"] == hashlib.sha256(run.paths.results.read_bytes()).hexdigest()
    assert marker["completed_utc"].endswith("+00:00")
    assert run.is_complete() and RunDir(tmp_path).is_complete()
    # Results edited behind the marker's back: no longer complete.
    run.paths.results.write_text('{"psnr": 26.0}\n')
    assert not run.is_complete()
    # Rewriting results withdraws the marker until the run is marked again.
    run.mark_complete()
    run.write_results({"psnr": 27.0})
    assert not run.paths.done.exists() and not run.is_complete()


def test_failed_run_records_step_error_and_traceback(tmp_path):
    run = RunDir.create(tmp_path)
    run.mark_failed(120, "RuntimeError: loss is NaN", "Traceback (most recent call last):\n  ...\n")
    failed = json.loads(run.paths.failed.read_text())
    assert failed["step"] == 120 and failed["error"] == "RuntimeError: loss is NaN" and "failed_utc" in failed
    assert run.paths.traceback.read_text().startswith("Traceback")
    assert run.is_failed() and not run.is_complete()
    # A later successful attempt in the same folder clears the failure record.
    run.write_results({"psnr": 20.0})
    run.mark_complete()
    assert run.is_complete() and not run.is_failed() and not run.paths.traceback.exists()


def test_curve_rows_append_under_the_first_rows_header(tmp_path):
    run = RunDir.create(tmp_path)
    run.curve_row({"step": 100, "psnr": 20.5})
    run.curve_row({"psnr": 21.0, "step": 200})  # key order does not matter
    # A resumed run (new object on the same folder) keeps appending under the file's header.
    RunDir(tmp_path).curve_row({"step": 300, "psnr": 21.25})
    assert read_rows(run.paths.curve) == [["step", "psnr"], ["100", "20.5"], ["200", "21.0"], ["300", "21.25"]]
    with pytest.raises(ValueError, match="unexpected \\['ssim'\\]"):
        run.curve_row({"step": 400, "psnr": 22.0, "ssim": 0.8})
    run.step_log_row({"step": 1, "loss": 0.5, "step_ms": 12.5})
    assert read_rows(run.paths.steps) == [["step", "loss", "step_ms"], ["1", "0.5", "12.5"]]


def test_a_new_attempt_starts_its_appended_files_afresh(tmp_path):
    """An interrupted run left curve rows, a log line and a marker; the next attempt in the same
    folder must not carry them in front of its own rows."""
    first = RunDir.create(tmp_path / "run")
    first.curve_row({"train_s": 1.0, "step": 10})
    first.log("old line")
    first.mark_failed(3, "boom", "trace")
    again = RunDir.create(tmp_path / "run")
    again.start_attempt()
    again.curve_row({"train_s": 0.5, "step": 5, "psnr": 20.0})
    assert (tmp_path / "run" / "curve.csv").read_text().splitlines() == ["train_s,step,psnr", "0.5,5,20.0"]
    assert not (tmp_path / "run" / "log.txt").exists() and not again.is_failed()
