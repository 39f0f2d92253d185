"""The scene scale's two rules on a lighthouse sweep (the built-in generator's playroom, 4 x 2.6
x 3.6 m): the camera rule measures the arm's swing, the points rule the room."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lhgs.data import scene_scale
from lhgs.data.capture import Capture
from lhgs.geometry.convention import backproject_zdepth
from lhgs.sweep.grid import load_grid
from lhgs.sweep.plan import row_config
from lhgs.synth import SCENES, generate

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("scale")
    return Capture.load(generate("playroom", root))


def surface_points(capture: Capture, every: int = 4) -> np.ndarray:
    """[N, 3] world points of the room's surfaces seen by every ``every``-th frame (true depth and
    poses): what an init recovers, without an init's errors."""
    out = []
    for i in range(0, len(capture.frames), every):
        depth = capture.gt_depth(i)
        cam = backproject_zdepth(depth, capture.frames[i].intrinsics.K())[depth > 0]  # [M, 3]
        c2w = np.linalg.inv(capture.viewmats([i], gt=True)[0])
        out.append(cam @ c2w[:3, :3].T + c2w[:3, 3])
    return np.concatenate(out)


def test_the_points_rule_measures_the_room_and_the_camera_rule_the_swing(sweep):
    half_diagonal = float(np.linalg.norm(SCENES["playroom"]().room_size_m)) / 2  # 3.0 m
    by_points = scene_scale.from_points(surface_points(sweep))
    by_cameras = scene_scale.from_cameras(torch.as_tensor(sweep.viewmats(sweep.train_indices), dtype=torch.float32))
    assert half_diagonal / 2 <= by_points <= 2 * half_diagonal
    assert by_cameras < half_diagonal / 5 and by_cameras < by_points / 5


def test_the_points_rule_ignores_a_few_strays():
    g = np.random.default_rng(0)
    room = g.uniform(-2, 2, (10_000, 3))
    strays = np.full((50, 3), 1e4)  # half a percent of the points, 10 km off
    with_strays = scene_scale.from_points(np.concatenate([room, strays]))
    assert with_strays == pytest.approx(scene_scale.from_points(room), rel=0.02)
    assert scene_scale.from_points(np.zeros((0, 3))) == 0.0


PAPER_STUDIES = ("baselines/paper_main.toml", "ablations/paper_init.toml", "ablations/paper_modules.toml",
                 "ablations/paper_priors.toml", "ablations/seeds.toml")


@pytest.mark.parametrize("study", PAPER_STUDIES)
def test_the_paper_studies_keep_the_papers_camera_rule(study):
    """The methods' own defaults differ (docs/decisions.md); the studies that reproduce the paper
    train every row under its code base's rule, so their run ids and tracked runs stay valid."""
    grid = load_grid(ROOT / study)
    assert {row_config(grid, spec).scene_scale_rule for spec in grid.runs} == {"cameras"}

