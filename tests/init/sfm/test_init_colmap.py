"""ARKit+COLMAP initialization: triangulation with the device poses held fixed."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lhgs.config import from_dict
from lhgs.data.capture import Capture
from lhgs.errors import ConfigError, InitError
from lhgs.init.sfm.arkit_colmap import ArkitColmapInit
from lhgs.registry import get
from tests.fixtures.sfm_box_room import distance_to_walls_m, write_box_room


@pytest.fixture(scope="module")
def room(tmp_path_factory) -> Capture:
    return Capture.load(write_box_room(tmp_path_factory.mktemp("room"), n_frames=24))


@pytest.fixture(scope="module")
def result(room):
    return ArkitColmapInit().run(room)


def test_registered_under_its_name():
    assert get("init", "arkit_colmap") is ArkitColmapInit


def test_points_lie_on_the_textured_walls(result):
    dist = distance_to_walls_m(result.points.means)
    assert len(result.points) > 500
    assert np.median(dist) < 0.02
    assert np.percentile(dist, 90) < 0.10
    assert result.viewmats is None  # the device poses are kept


def test_colours_and_frames_come_from_the_training_images(room, result):
    pts = result.points
    assert pts.colors.dtype == np.float32 and 0.0 <= pts.colors.min() and pts.colors.max() <= 1.0
    assert set(np.unique(pts.frame_ids)) <= set(room.train_indices)
    # A point's colour is the texture where it was seen: reproject into its frame and compare.
    f = int(np.bincount(pts.frame_ids).argmax())
    sel = pts.frame_ids == f
    V, K = room.frames[f].viewmat, room.frames[f].intrinsics.K()
    cam = pts.means[sel] @ V[:3, :3].T + V[:3, 3]
    px = cam[:, :2] / cam[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    image = room.image(f)
    sampled = image[px[:, 1].astype(int).clip(0, 119), px[:, 0].astype(int).clip(0, 159)]
    assert np.median(np.abs(sampled - pts.colors[sel])) < 0.1


def test_points_follow_a_rigid_change_of_the_device_world(tmp_path, room, result):
    """Poses are held fixed, so translating every device pose moves the triangulated
    points by exactly that translation."""
    shift = np.array([1.0, -2.0, 0.5])
    meta = json.loads((room.root / "transforms.json").read_text())
    for frame in meta["frames"]:
        frame["transform_matrix"] = (np.array(frame["transform_matrix"])
                                     + np.pad(shift[:, None], ((0, 1), (3, 0)))).tolist()
    moved_root = tmp_path / "moved"
    moved_root.mkdir()
    for sub in ("images", "depth"):
        (moved_root / sub).symlink_to(room.root / sub)
    (moved_root / "transforms.json").write_text(json.dumps(meta))
    moved = ArkitColmapInit().run(Capture.load(moved_root))
    # Float round-off may tip a borderline point across a filter threshold, nothing more.
    assert abs(len(moved.points) - len(result.points)) <= 0.01 * len(result.points)
    gap, _ = cKDTree(result.points.means).query(moved.points.means - shift)
    assert np.mean(gap < 1e-3) > 0.99


def test_textureless_capture_is_a_clear_error(tmp_path):
    blank = Capture.load(write_box_room(tmp_path, n_frames=8, textured=False))
    with pytest.raises(InitError, match="no verified feature matches"):
        ArkitColmapInit().run(blank)


def test_too_few_points_is_a_clear_error(room):
    with pytest.raises(InitError, match="min_points = 1000000"):
        ArkitColmapInit(min_points=1_000_000).run(room)


def test_config_is_strict():
    assert from_dict(ArkitColmapInit, {"features": {"upscale": 1.0}}).features.upscale == 1.0
    with pytest.raises(ConfigError, match="upscale"):
        from_dict(ArkitColmapInit, {"features": {"upscale": 0.5}})
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(ArkitColmapInit, {"matcher": "exhaustive"})
