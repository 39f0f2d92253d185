"""Phone exports load with their variations named (NeRFCapture's offline layout, a
nerfstudio-style folder), and `lhgs import` rewrites them canonically, the original untouched."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from lhgs.cli import EXIT_BAD_INPUT, main
from lhgs.data.capture import Capture
from lhgs.data.importer import import_capture
from lhgs.data.validate import validate_capture
from lhgs.errors import CaptureError
from tests.fixtures.analytic_room import write_room
from tests.fixtures.phone_exports import DEPTH_UNIT_M, write_nerfcapture, write_nerfstudio


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return write_room(tmp_path_factory.mktemp("room"), n_frames=10, width=40, height=30)


@pytest.fixture
def nerfcapture(room, tmp_path):
    return write_nerfcapture(room, tmp_path / "nerfcapture")


def _digest(folder) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_nerfcapture_export_loads_with_its_deviations_named(room, nerfcapture):
    capture = Capture.load(nerfcapture)
    assert len(capture) == 10 and capture.test_indices == [0, 8]  # no split: every 8th frame
    assert capture.frames[3].image_path.name == "3.png" and capture.frames[3].timestamp == 1.5
    lines = " | ".join(capture.deviations)
    for expected in ("file_path without an extension, resolved to .png (10 frames)", "no frame has 'split'",
                     "NeRFCapture's 'depth_path'", "value x 0.0001 (depth_integer_scale)"):
        assert expected in lines
    sensor = capture.sensor_depth(3)
    assert sensor.shape == (15, 20)  # the sensor's own resolution, not the image's
    truth = room.gt_depth(3)[::2, ::2]  # nearest-pixel halving of the 40x30 true depth
    np.testing.assert_allclose(sensor, truth, atol=DEPTH_UNIT_M)  # the PNG's quantisation
    summary = "\n".join(validate_capture(nerfcapture).lines())
    assert "sensor depth: 20x15 on all frames" in summary and "- file_path without an extension" in summary
    np.testing.assert_array_equal(capture.image(3), room.image(3))  # 8-bit PNG: the same pixels


def test_a_nerfstudio_folder_loads_with_its_deviations_named(room, tmp_path):
    capture = Capture.load(write_nerfstudio(room, tmp_path / "ns"))
    assert capture.frames[1].intrinsics.fx == pytest.approx(room.frames[1].intrinsics.fx * 1.01)
    assert capture.frames[2].intrinsics == room.frames[2].intrinsics
    assert "per-frame intrinsics that differ from the top level's" in capture.deviations
    summary = "\n".join(validate_capture(capture.root).lines())
    assert "images: .jpg all frames" in summary and "sensor depth: none" in summary
    # JPEG at quality 95, its chroma halved: 3 % mean on a 40x30 image of saturated walls
    assert np.abs(capture.image(4) - room.image(4)).mean() < 0.05


def test_the_canonical_capture_names_no_deviation(room):
    assert room.deviations == []
    assert "  deviations from the capture format: none" in validate_capture(room.root).lines()


def test_import_writes_a_canonical_capture_and_keeps_the_original(nerfcapture, tmp_path):
    before = _digest(nerfcapture)
    out = tmp_path / "canonical"
    assert main(["import", str(nerfcapture), "--out", str(out), "--res", "20x15"]) == 0
    assert _digest(nerfcapture) == before
    copy = Capture.load(out)
    assert copy.deviations == [] and copy.test_indices == [0, 8]  # the split written out
    source = Capture.load(nerfcapture)
    for a, b in zip(source.frames, copy.frames):
        assert (b.intrinsics.width, b.intrinsics.height) == (20, 15)
        assert (b.intrinsics.fx, b.intrinsics.cx, b.intrinsics.cy) == pytest.approx(
            (a.intrinsics.fx / 2, a.intrinsics.cx / 2, a.intrinsics.cy / 2))
        np.testing.assert_array_equal(b.c2w_gl, a.c2w_gl)
        assert b.timestamp == a.timestamp
        np.testing.assert_array_equal(copy.sensor_depth(b.index), source.sensor_depth(a.index))
    # An area average of 2x2 blocks, as training reads a smaller image.
    image = source.image(5)
    np.testing.assert_allclose(copy.image(5), image.reshape(15, 2, 20, 2, 3).mean(axis=(1, 3)), atol=1 / 255)
    assert "file_path without an extension, resolved to .png (10 frames)" in copy.scene_info["import_deviations"]


def test_import_never_writes_over_a_capture(nerfcapture, tmp_path):
    out = tmp_path / "canonical"
    import_capture(nerfcapture, out)
    written = (out / "transforms.json").read_text()
    with pytest.raises(CaptureError, match="exists: import writes a new capture"):
        import_capture(nerfcapture, out)
    assert (out / "transforms.json").read_text() == written
    assert main(["import", str(nerfcapture), "--out", str(out)]) == EXIT_BAD_INPUT
    with pytest.raises(CaptureError, match="is the source folder"):
        import_capture(nerfcapture, nerfcapture / "again" / "..")


def test_bad_sensor_depth_is_named(nerfcapture):
    meta = json.loads((nerfcapture / "transforms.json").read_text())
    meta["frames"][2]["sensor_depth_file_path"] = meta["frames"][2]["depth_path"]
    (nerfcapture / "transforms.json").write_text(json.dumps(meta))
    with pytest.raises(CaptureError, match=r"frames\[2\].depth_path.*not both"):
        Capture.load(nerfcapture)
    del meta["frames"][2]["sensor_depth_file_path"]
    (nerfcapture / "images" / "2.depth.png").write_bytes(b"not a png")
    (nerfcapture / "transforms.json").write_text(json.dumps(meta))
    with pytest.raises(CaptureError, match=r"frames\[2\].sensor_depth_file_path.*unreadable map"):
        Capture.load(nerfcapture).sensor_depth(2)
