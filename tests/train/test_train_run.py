"""One run end to end (``lhgs train`` and ``lhgs.train.run.run``): the run directory describes
itself and finishes with DONE; one seed gives one result; the exported Gaussians round-trip; a
diverged run leaves FAILED.json and no results."""

from __future__ import annotations

import csv
import json

import pytest
import torch

from lhgs.cli import EXIT_BAD_INPUT, main
from lhgs.config import from_dict
from lhgs.data.capture import Capture
from lhgs.eval.predictions import read_views
from lhgs.model.ply import read_gaussian_ply, write_gaussian_ply
from lhgs.run.rundir import RunDir
from lhgs.train.config import TrainConfig, load_train_config, resolved
from lhgs.train.guard import NonFiniteError
from lhgs.train.loop import train
from lhgs.train.run import run
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (module-wide autouse fixtures)

# LighthouseGS (pose and tone corrections, every regularizer) on the smoke profile, shortened:
# 10 steps give the 5 curve points of the profile's curve_every; 3 test-time refinement steps.
OVERRIDES = ["steps=10", "init.target_points=3000", "backend.name=cpu", "eval.ttr_steps=3"]


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    # With drift and auto-exposure, so the pose and tone scores of the corrections exist.
    return smoke_capture(tmp_path_factory.mktemp("capture"), frames=12, width=48, height=36)


@pytest.fixture(scope="module")
def cli_run(capture_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "cli"
    argv = ["train", str(capture_dir), "--method", "lighthousegs", "--profile", "smoke", "--out", str(out)]
    assert main(argv + [arg for item in OVERRIDES for arg in ("--set", item)]) == 0
    return out


def read_json(path):
    return json.loads(path.read_text())


def test_run_directory_describes_itself(cli_run):
    config = read_json(cli_run / "config.json")
    cfg = load_train_config("lighthousegs", "smoke", OVERRIDES)
    assert resolved(from_dict(TrainConfig, config)) == config == json.loads(json.dumps(resolved(cfg)))
    assert read_json(cli_run / "overrides.json") == OVERRIDES
    env = read_json(cli_run / "environment.json")
    assert {"git_sha", "python", "torch_version", "device"} <= set(env)
    with (cli_run / "curve.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["train_s", "step", "n_gaussians", "psnr", "ssim"]
    assert [int(r[1]) for r in rows[1:]] == [2, 4, 6, 8, 10]
    train_s = [float(r[0]) for r in rows[1:]]
    assert train_s == sorted(train_s) and train_s[0] > 0


def test_predictions_are_on_disk(cli_run, capture_dir):
    test_frames = Capture.load(capture_dir).test_indices
    for folder in ("predictions", "predictions_ttr"):
        views = read_views(cli_run / folder)
        assert [v["frame"] for v in views] == test_frames
        for view in views:
            assert (cli_run / folder / view["image"]).is_file() and (cli_run / folder / view["depth"]).is_file()
            assert (view["width"], view["height"]) == (48, 36) and len(view["viewmat"]) == 4
    # Refinement moved the test views' corrections (here the biases: a 10-step smoke model is
    # nearly transparent, which leaves the poses and gains almost no gradient).
    before, after = (read_views(cli_run / f) for f in ("predictions", "predictions_ttr"))
    assert all(a["bias"] != b["bias"] for a, b in zip(after, before))


def test_results_hold_every_score_and_timing(cli_run):
    results = read_json(cli_run / "results.json")
    for key in ("psnr", "ssim", "psnr_ttr", "ssim_ttr", "train_s", "eval_s", "peak_mem_mb"):
        assert isinstance(results[key], float) and results[key] > 0, key
    assert results["lpips"] is None and results["lpips_ttr"] is None
    assert isinstance(results["lpips_unavailable"], str) and results["lpips_unavailable"]
    assert any(k.startswith("pose_train_") for k in results) and any(k.startswith("tone_train_") for k in results)
    assert results["n_gaussians"] > 0 and results["steps"] == 10 and results["all_pruned"] is False
    assert results["ids"]["method"] == "lighthousegs" and results["ids"]["scene"] == "playroom"


def test_done_is_written_last(cli_run):
    done = cli_run / "DONE"
    assert RunDir(cli_run).is_complete() and not (cli_run / "FAILED.json").exists()
    last = max(p.stat().st_mtime_ns for p in cli_run.rglob("*") if p.is_file() and p != done)
    assert done.stat().st_mtime_ns >= last


def test_one_seed_gives_one_result(cli_run, capture_dir, tmp_path):
    again = run(capture_dir, load_train_config("lighthousegs", "smoke", OVERRIDES), tmp_path / "again", OVERRIDES,
                live=False)
    first = read_json(cli_run / "results.json")
    for key in ("psnr", "ssim", "psnr_ttr", "ssim_ttr", "n_gaussians", "pose_train_rot_deg_mean"):
        assert again[key] == first[key], key
    assert again["ids"]["run_id"] == first["ids"]["run_id"]


def test_exported_gaussians_match_the_run(cli_run):
    params = read_gaussian_ply(cli_run / "gaussians.ply")
    assert len(params["means"]) == read_json(cli_run / "results.json")["n_gaussians"]
    assert all(bool(torch.isfinite(v).all()) for v in params.values())


def test_ply_round_trips_the_trained_model_exactly(capture_dir, tmp_path):
    trained = train(Capture.load(capture_dir), load_train_config("lighthousegs", "smoke", OVERRIDES[:3] + ["steps=4"]))
    write_gaussian_ply(tmp_path / "g.ply", trained.model.params)
    back = read_gaussian_ply(tmp_path / "g.ply")
    assert set(back) == set(trained.model.params)
    for name, value in trained.model.params.items():
        assert torch.equal(back[name], value.detach()), name


def test_diverged_run_leaves_failed_and_no_results(capture_dir, tmp_path):
    overrides = OVERRIDES + ["optim.scales_lr=5e3"]  # 1e6 x the default: scales overflow on step 1
    with pytest.raises(NonFiniteError):
        run(capture_dir, load_train_config("lighthousegs", "smoke", overrides), tmp_path / "bad", overrides, live=False)
    failed = read_json(tmp_path / "bad" / "FAILED.json")
    assert failed["step"] == 1 and "scales" in failed["error"]
    assert (tmp_path / "bad" / "traceback.txt").is_file()
    assert not (tmp_path / "bad" / "results.json").exists() and not (tmp_path / "bad" / "DONE").exists()


def test_cli_reports_a_diverged_run_as_an_error(capture_dir, tmp_path, capsys):
    argv = ["train", str(capture_dir), "--method", "3dgs", "--profile", "smoke", "--out", str(tmp_path / "bad")]
    assert main(argv + ["--set", "steps=3", "--set", "init.target_points=3000", "--set",
                        "optim.scales_lr=5e3"]) == EXIT_BAD_INPUT
    # At 3 steps a curve point follows every step: its render after step 0 is the first to meet
    # the overflowed scales, and the error names the step that produced them.
    assert "step 0: scales is not finite" in capsys.readouterr().err
    assert (tmp_path / "bad" / "FAILED.json").is_file() and not (tmp_path / "bad" / "DONE").exists()


def test_a_capture_without_test_views_trains_and_reports_no_image_metrics(tmp_path):
    from tests.fixtures.analytic_room import write_room

    capture = write_room(tmp_path / "box", n_frames=8, width=32, height=24)  # every frame a train view
    assert Capture.load(capture.root).test_indices == []
    cfg = load_train_config("lighthousegs", "smoke", ["steps=5", "init.target_points=500", "eval.ttr_steps=1"])
    results = run(capture.root, cfg, tmp_path / "run", live=False)
    assert results["psnr"] is None and results["psnr_ttr"] is None and results["n_gaussians"] > 0
    stored = json.loads((tmp_path / "run" / "results.json").read_text())
    assert stored["psnr"] is None and (tmp_path / "run" / "DONE").exists()
