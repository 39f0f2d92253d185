"""`lhgs regress` on hand-made runs of several seeds: tolerances from the reference's own spread
(k·σ, the floor, the fixed one of a single seed, --tol), missing seeds, the environment sidecar
written by --update and named on failure, and references from before the seed column."""

from __future__ import annotations

import json

import pandas as pd

from lhgs.cli import main
from lhgs.report.collect import collect
from lhgs.report.regress import read_reference, run_environments
from lhgs.run.rundir import RunDir
from tests.fixtures.report_fixtures import make_sweep

NUMERICS = {"mode": "reproducible", "isa": "x86-64-v3", "kernel_build": "v3-gcc12", "torch_threads": 1,
            "kernel_threads": 2, "cpu_model": "Xeon A", "cpu_wider_than_v3": [], "cpu_flags_sha": "ab12"}


def make_runs(root, psnr_by_seed, numerics=NUMERICS, n_gaussians=1000):
    """Finished runs of 3dgs on bedroom, one per seed, with an environment.json (no sweep index:
    each run is a row labelled by its method)."""
    for seed, psnr in psnr_by_seed.items():
        run = RunDir.create(root / f"s{seed}")
        run.write_environment({"platform": "Linux", "torch_threads": 1, **({"numerics": numerics} if numerics else {})})
        run.write_results({"ids": {"run_id": f"r{seed}", "method": "3dgs", "scene": "bedroom", "seed": seed},
                           "psnr": psnr, "ssim": 0.9, "n_gaussians": n_gaussians})
        run.mark_complete()
    return root


def write_ref(path, metric, values_by_seed):
    lines = [f"bedroom,3dgs,{seed},{metric},{value}" for seed, value in values_by_seed.items()]
    path.write_text("scene,label,seed,metric,value\n" + "\n".join(lines) + "\n")
    return path


def regress(runs, ref, *extra):
    return main(["regress", str(runs), "--reference", str(ref), *extra])


def test_a_multi_seed_reference_passes_within_k_sigma_and_fails_outside(tmp_path, capsys):
    # σ = 0.2 over 3 seeds, 3 runs: tol = 3 · 0.2 · sqrt(1/3 + 1/3) = 0.49 around the mean 27.2.
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.0, 1: 27.2, 2: 27.4})
    assert regress(make_runs(tmp_path / "near", {0: 27.4, 1: 27.6, 2: 27.8}), ref) == 0
    assert regress(make_runs(tmp_path / "far", {0: 27.6, 1: 27.8, 2: 28.0}), ref) == 1
    out = capsys.readouterr().out
    assert "reference 27.2 (mean of 3 seeds) | now 27.8 (mean of 3 seeds) | tol 0.49 = 3σ·0.82 over 3 seeds" in out


def test_a_single_seed_reference_keeps_the_fixed_tolerance(tmp_path, capsys):
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.0})
    assert regress(make_runs(tmp_path / "near", {0: 27.25}), ref) == 0
    assert regress(make_runs(tmp_path / "far", {0: 27.35}), ref) == 1
    assert "| now 27.35 | tol 0.3 (fixed, one seed)" in capsys.readouterr().out
    assert regress(tmp_path / "far", ref, "--tol", "psnr=0.5") == 0


def test_the_floor_applies_where_the_seeds_agree(tmp_path, capsys):
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.0, 1: 27.0})
    assert regress(make_runs(tmp_path / "near", {0: 27.04, 1: 27.04}), ref) == 0
    assert regress(make_runs(tmp_path / "far", {0: 27.06, 1: 27.06}), ref) == 1
    assert "tol 0.05 (floor)" in capsys.readouterr().out
    count = write_ref(tmp_path / "count.csv", "n_gaussians", {0: 2000, 1: 2000})  # relative: 1 % of 2000
    assert regress(make_runs(tmp_path / "n19", {0: 0, 1: 0}, n_gaussians=2019), count) == 0
    assert regress(make_runs(tmp_path / "n21", {0: 0, 1: 0}, n_gaussians=2021), count) == 1
    assert "tol 20 (floor)" in capsys.readouterr().out


def test_a_reference_seed_without_a_run_fails(tmp_path, capsys):
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.0, 1: 27.2, 2: 27.4})
    assert regress(make_runs(tmp_path / "runs", {0: 27.0, 1: 27.2}), ref) == 1
    assert "now: no run for seed 2" in capsys.readouterr().out


def test_a_failure_names_both_environments_and_what_differs(tmp_path, capsys):
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.0})
    moved = {"mode": "native", "isa": "native", "cpu_model": "Epyc B", "cpu_wider_than_v3": ["avx512f"]}
    runs = make_runs(tmp_path / "runs", {0: 28.0}, numerics={**NUMERICS, **moved})
    assert regress(runs, ref) == 1
    assert "reference environment not recorded" in capsys.readouterr().out
    (tmp_path / "ref.env.json").write_text(json.dumps({"environments": [NUMERICS]}))
    assert regress(runs, ref) == 1
    out = capsys.readouterr().out.splitlines()
    shown = "torch_threads=1, kernel_threads=2"
    assert f"reference made under: mode=reproducible, isa=x86-64-v3, {shown}, cpu_model=Xeon A" in out
    assert f"these runs made under: mode=native, isa=native, {shown}, cpu_model=Epyc B" in out
    assert "differs: mode, isa, cpu_model, cpu_wider_than_v3" in out


def test_runs_from_before_the_numerics_record_name_what_they_have(tmp_path):
    runs = make_runs(tmp_path / "runs", {0: 27.0, 1: 27.1}, numerics=None)
    assert run_environments(collect(runs)) == [{"platform": "Linux", "torch_threads": 1}]


def test_update_writes_seeds_and_the_environment_and_then_passes(tmp_path):
    runs = make_runs(tmp_path / "runs", {0: 27.0, 1: 27.3, 2: 27.1})
    ref = tmp_path / "ref" / "smoke.csv"
    assert regress(runs, ref, "--update") == 0
    frame = pd.read_csv(ref)
    assert list(frame.columns) == ["scene", "label", "seed", "metric", "value"]
    assert sorted(frame[frame["metric"] == "psnr"]["seed"]) == [0, 1, 2]
    assert json.loads((tmp_path / "ref" / "smoke.env.json").read_text()) == {"environments": [NUMERICS]}
    assert regress(runs, ref) == 0


def test_update_refuses_runs_that_did_not_finish(tmp_path, capsys):
    ref = tmp_path / "ref.csv"
    assert regress(make_sweep(tmp_path / "sweep"), ref, "--update") == 1
    assert "bedroom | 3dgs + tone | seed 0: run missing" in capsys.readouterr().err
    assert not ref.exists() and not (tmp_path / "ref.env.json").exists()


def test_a_reference_without_a_seed_column_reads_as_seed_0(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text("scene,label,metric,value\nbedroom,3dgs,psnr,27.1\n")
    assert read_reference(ref)["seed"].tolist() == [0]
    assert regress(make_runs(tmp_path / "runs", {0: 27.0}), ref) == 0


def test_exact_asks_for_every_seed_to_its_last_written_digit(tmp_path, capsys):
    ref = write_ref(tmp_path / "ref.csv", "psnr", {0: 27.1234, 1: 27.5})
    # Equal as the reference writes values (6 significant digits), though not in the 7th.
    assert regress(make_runs(tmp_path / "same", {0: 27.12340004, 1: 27.5}), ref, "--exact") == 0
    assert "all 2 reference values equal" in capsys.readouterr().out
    # Within every tolerance, yet one seed moved in its 5th decimal: exact fails and says which.
    moved = make_runs(tmp_path / "moved", {0: 27.12346, 1: 27.5})
    assert regress(moved, ref) == 0
    assert regress(moved, ref, "--exact") == 1
    assert "now differs: seed 0: 27.1235 against 27.1234 | tol exact" in capsys.readouterr().out
    assert regress(moved, ref, "--exact", "--tol", "psnr=1") == 2
