"""Capture folders from the generator: format, split rule, scene sizes and determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lhgs.data import Capture
from lhgs.errors import ConfigError
from lhgs.synth import SCENES, SweepConfig, SynthConfig, box_room, generate
from lhgs.synth.room.raycast import closest_hit

TINY = SynthConfig(width=40, height=30, frames=10)


def folder_bytes(root) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_split_is_explicit_every_eighth_frame(tmp_path):
    root = generate("playroom", tmp_path, TINY)
    frames = json.loads((root / "transforms.json").read_text())["frames"]
    assert [f["split"] for f in frames] == ["test" if i % 8 == 0 else "train" for i in range(10)]
    cap = Capture.load(root)
    assert cap.test_indices == [0, 8]
    for key in ("depth_file_path", "normal_file_path", "prior_depth_file_path", "prior_normal_file_path"):
        assert cap.has(key)
    assert cap.has_gt_poses


def test_same_arguments_write_identical_bytes(tmp_path):
    a = folder_bytes(generate("studio", tmp_path / "a", TINY))
    b = folder_bytes(generate("studio", tmp_path / "b", TINY))
    assert a.keys() == b.keys() and a == b
    c = folder_bytes(generate("studio", tmp_path / "c", SynthConfig(width=40, height=30, frames=10, seed=1)))
    assert c["transforms.json"] != a["transforms.json"]


def test_scenes_differ_in_size_and_radius():
    scenes = [build() for build in SCENES.values()]
    assert len({s.room_size_m for s in scenes}) == 5
    assert {s.sweep_radius_m for s in scenes} == {0.2, 0.3}
    for s in scenes:
        # Small rooms get the small circle.
        floor = s.room_size_m[0] * s.room_size_m[2]
        assert s.sweep_radius_m == (0.2 if floor < 16 else 0.3), s.name
        assert 1.4 <= s.sweep_centre_m[1] <= 1.6
        kinds = {type(p).__name__ for p in s.objects}
        assert {"Box", "Sphere", "Cylinder", "Quad"} <= kinds, s.name
        assert len(s.lights) == 2 and any(p.name.startswith("window") for p in s.objects)


def test_the_camera_ring_is_free_of_furniture():
    """Nothing lies within 10 cm beyond the camera circle, at and around camera height."""
    for build in SCENES.values():
        s = build()
        angle = np.linspace(0, 2 * np.pi, 90, endpoint=False)
        for dy in (-0.05, 0.0, 0.05):
            o = np.repeat(np.float32(s.sweep_centre_m)[:, None] + np.float32([[0], [dy], [0]]), angle.size, axis=1)
            d = np.stack([np.sin(angle), np.zeros_like(angle), -np.cos(angle)]).astype(np.float32)
            t, ids = closest_hit(s.primitives, o, d)
            nearest = int(np.argmin(t))
            assert t.min() > s.sweep_radius_m + 0.1, f"{s.name}: {s.primitives[ids[nearest]].name} at {t.min():.2f} m"


def test_box_room_and_radius_override(tmp_path):
    cfg = SynthConfig.ideal(width=40, height=30, frames=4, sweep=SweepConfig(radius_m=0.25, height_jitter_m=0.0))
    cap = Capture.load(generate(box_room(), tmp_path, cfg))
    centre = np.array(cap.scene_info["sweep_centre_m"])
    for f in cap.frames:
        assert np.linalg.norm(f.gt_c2w_gl[:3, 3] - centre) == pytest.approx(0.25)


def test_unknown_scene_and_bad_config_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown scene 'attic'"):
        generate("attic", tmp_path, TINY)
    with pytest.raises(ConfigError, match="spp = 5"):
        generate("bedroom", tmp_path, SynthConfig(spp=5))
