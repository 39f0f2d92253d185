"""The init cache: a second call hits; a changed config or capture misses."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lhgs.data.capture import Capture
from lhgs.init.cache import CACHE_ENV, default_cache_dir, load_or_run
from lhgs.init.random_box import RandomBox
from tests.fixtures.analytic_room import write_room


@pytest.fixture()
def capture(tmp_path):
    return write_room(tmp_path / "room", n_frames=4, width=32, height=24)


def test_second_call_hits_and_returns_the_same_points(capture, tmp_path):
    first, hit1 = load_or_run(capture, RandomBox(num_points=500), tmp_path / "cache")
    second, hit2 = load_or_run(capture, RandomBox(num_points=500), tmp_path / "cache")
    assert (hit1, hit2) == (False, True)
    np.testing.assert_array_equal(first.points.means, second.points.means)
    assert second.stats["points"] == 500 and "time_s" in second.stats


def test_changed_config_or_capture_misses(capture, tmp_path):
    load_or_run(capture, RandomBox(num_points=500), tmp_path / "cache")
    assert not load_or_run(capture, RandomBox(num_points=500, seed=1), tmp_path / "cache")[1]
    prior = capture.frames[1].maps["prior_depth_file_path"]
    np.save(prior, np.load(prior) * 1.01)
    os.utime(prior, ns=(1, 1))  # a distinct mtime whatever the file system's clock resolution
    assert not load_or_run(Capture.load(capture.root), RandomBox(num_points=500), tmp_path / "cache")[1]


def test_default_location(capture, tmp_path, monkeypatch):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert default_cache_dir(capture) == capture.root / ".lhgs_cache"
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "elsewhere"))
    assert default_cache_dir(capture) == tmp_path / "elsewhere"
