"""`lhgs init` end to end through lhgs.cli.main, and the PLY round trip."""

from __future__ import annotations

import json

import numpy as np

from lhgs.cli import EXIT_BAD_INPUT, main
from lhgs.init.base import PointCloud
from lhgs.init.ply import read_ply, write_ply
from tests.fixtures.analytic_room import box_distance, write_room


def test_init_writes_ply_and_report(tmp_path, capsys):
    write_room(tmp_path / "room", n_frames=8, width=48, height=36)
    ply, report = tmp_path / "out" / "points.ply", tmp_path / "out" / "init.json"
    args = ["init", str(tmp_path / "room"), "--init", "plane_scaffold", "--out", str(ply), "--report", str(report),
            "--cache-dir", str(tmp_path / "cache")]
    assert main(args) == 0
    cloud = read_ply(ply)
    data = json.loads(report.read_text())
    assert len(cloud) == data["stats"]["points"] > 0
    assert np.percentile(box_distance(cloud.means.astype(np.float64)), 99) < 1e-3
    assert data["quality"]["completeness_5cm"] > 0.95 and data["cache_hit"] is False
    summary = capsys.readouterr().out  # the gauge-fixed figures beside the raw ones
    assert f"completeness_gauge_5cm {data['quality']['completeness_gauge_5cm']:.4g}" in summary
    assert main(args) == 0 and json.loads(report.read_text())["cache_hit"] is True


def test_bad_inputs_give_one_line_errors(tmp_path, capsys):
    write_room(tmp_path / "room", n_frames=2, width=16, height=12)
    assert main(["init", str(tmp_path / "room"), "--init", "nope"]) == EXIT_BAD_INPUT
    assert main(["init", str(tmp_path / "missing"), "--init", "random"]) == EXIT_BAD_INPUT
    (tmp_path / "bad.toml").write_text("num_pointz = 3\n")
    assert main(["init", str(tmp_path / "room"), "--init", "random", "--config",
                 str(tmp_path / "bad.toml")]) == EXIT_BAD_INPUT
    lines = capsys.readouterr().err.strip().split("\n")
    assert len(lines) == 3 and "'nope'" in lines[0] and "transforms.json" in lines[1] and "num_pointz" in lines[2]


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    normals = rng.standard_normal((50, 3)).astype(np.float32)
    normals[::3] = np.nan
    cloud = PointCloud(rng.standard_normal((50, 3)).astype(np.float32), rng.uniform(0, 1, (50, 3)).astype(np.float32),
                       normals)
    write_ply(tmp_path / "p.ply", cloud)
    back = read_ply(tmp_path / "p.ply")
    np.testing.assert_array_equal(back.means, cloud.means)
    np.testing.assert_array_equal(np.isnan(back.normals), np.isnan(cloud.normals))
    assert np.abs(back.colors - cloud.colors).max() <= 0.5 / 255 + 1e-7
