"""`lhgs priors`: Depth Anything V2 from a local folder (a tiny random-weight model saved by the
test), LiDAR maps, normals from depth; what is written, where it is recorded, and every refusal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lhgs.cli import EXIT_BAD_INPUT, main
from lhgs.data.capture import Capture
from lhgs.priors.add import BACKUP, PriorRequest, add_priors
from lhgs.priors.depth_anything import DepthAnything, WeightsError
from tests.fixtures.analytic_room import write_room
from tests.fixtures.phone_exports import write_nerfcapture
from tests.fixtures.tiny_depth_anything import save_tiny_depth_anything


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return save_tiny_depth_anything(tmp_path_factory.mktemp("da_v2"))


@pytest.fixture
def export(tmp_path):
    room = write_room(tmp_path / "room", n_frames=10, width=40, height=30)
    return write_nerfcapture(room, tmp_path / "export")


def test_depth_anything_writes_inverse_priors_and_normals(export, weights):
    before = (export / "transforms.json").read_bytes()
    assert main(["priors", str(export), "--depth", "depth_anything_v2", "--weights", str(weights),
                 "--batch-size", "3"]) == 0
    assert (export / BACKUP).read_bytes() == before  # the original kept beside the new index
    capture = Capture.load(export)
    assert capture.prior_depth_space == "inverse"
    assert capture.has("prior_depth_file_path") and capture.has("prior_normal_file_path")
    for f in capture.frames:
        assert f.maps["prior_depth_file_path"].parent.name == "depth_anything_v2"
        prior = capture.prior_depth(f.index)
        assert prior.shape == (30, 40) and prior.dtype == np.float32 and (prior >= 0).all()
    # The batches change nothing: a frame's map is the network's output for that image alone.
    alone = next(DepthAnything.from_folder(weights).predict([capture.image(7)]))
    np.testing.assert_allclose(capture.prior_depth(7), alone, rtol=1e-5, atol=1e-9)
    assert capture.prior_sources["depth"] == f"depth_anything_v2 (relative, {weights.name})"
    assert capture.prior_sources["normal"].startswith("from_depth (plane fits on depth_anything_v2")
    normals = capture.prior_normal(3)
    norm = np.linalg.norm(normals, axis=-1)
    assert np.allclose(norm[norm > 0], 1.0, atol=1e-5)


def test_a_metric_checkpoint_writes_depth_space(export, tmp_path):
    metric = save_tiny_depth_anything(tmp_path / "metric", metric=True)
    written = add_priors(export, PriorRequest(depth="depth_anything_v2", normal="none", weights=metric))
    assert written.depth_space == "depth" and Capture.load(export).prior_depth_space == "depth"


def test_lidar_priors_are_the_sensor_depth_at_the_image_size(export):
    assert main(["priors", str(export), "--depth", "lidar"]) == 0
    capture = Capture.load(export)
    assert capture.prior_depth_space == "depth" and capture.prior_sources["depth"].startswith("lidar")
    sensor = capture.sensor_depth(4)  # 20x15, the true depth's every other pixel
    prior = capture.prior_depth(4)
    # Bilinear between the sensor's pixel centres: image pixel 1 (centre 1.5) sits at sensor
    # coordinate 0.75, a quarter of the way from sensor pixel 0's centre to pixel 1's.
    np.testing.assert_allclose(prior[1, 1], 0.5625 * sensor[0, 0] + 0.1875 * (sensor[0, 1] + sensor[1, 0])
                               + 0.0625 * sensor[1, 1], rtol=1e-5)
    # Normals fitted to LiDAR depth of a box room, at a 20x15 sensor: 1.1 degrees in median
    # (nearest-pixel blocks gave 1.6).
    truth = write_room(export.parent / "truth", n_frames=10, width=40, height=30)
    cos = (capture.prior_normal(4) * truth.gt_normal(4)).sum(-1)
    assert np.median(np.degrees(np.arccos(np.clip(cos[cos != 0], -1, 1)))) < 1.5


def test_missing_and_wrong_weights_are_one_clear_line(export, tmp_path, capsys):
    before = (export / "transforms.json").read_bytes()
    missing = tmp_path / "nowhere"
    assert main(["priors", str(export), "--depth", "depth_anything_v2", "--weights", str(missing)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(missing) in err
    assert "config.json" in err and "nothing is downloaded" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.json").write_text(json.dumps({"model_type": "bert"}))
    with pytest.raises(WeightsError, match=r"missing preprocessor_config.json, model.safetensors / pytorch_model.bin"):
        DepthAnything.from_folder(empty)
    for name in ("preprocessor_config.json", "model.safetensors"):
        (empty / name).write_text("{}")
    with pytest.raises(WeightsError, match=r"model_type = 'bert'; expected 'depth_anything'"):
        DepthAnything.from_folder(empty)
    with pytest.raises(WeightsError, match="needs --weights DIR"):
        add_priors(export, PriorRequest(depth="depth_anything_v2"))
    assert (export / "transforms.json").read_bytes() == before and not (export / BACKUP).exists()


def test_priors_already_there_are_kept_without_overwrite(export, weights):
    add_priors(export, PriorRequest(depth="lidar"))
    held = (export / "transforms.json").read_bytes()
    assert main(["priors", str(export), "--depth", "depth_anything_v2", "--weights", str(weights)]) == EXIT_BAD_INPUT
    assert (export / "transforms.json").read_bytes() == held
    add_priors(export, PriorRequest(depth="depth_anything_v2", weights=weights, overwrite=True))
    capture = Capture.load(export)
    assert capture.prior_depth_space == "inverse" and (export / "priors" / "depth" / "lidar" / "0004.npy").is_file()
    # The backup is the first original, which held no prior at all.
    assert "prior_depth_file_path" not in json.loads((export / BACKUP).read_text())["frames"][0]


def test_an_interrupted_run_leaves_the_index_as_it_was(export, weights, monkeypatch):
    before = (export / "transforms.json").read_bytes()

    def broken(self, images, batch_size=4):
        for k, image in enumerate(images):
            if k == 4:
                raise RuntimeError("out of memory")
            yield np.ones(image.shape[:2], np.float32)

    monkeypatch.setattr(DepthAnything, "predict", broken)
    with pytest.raises(RuntimeError, match="out of memory"):
        add_priors(export, PriorRequest(depth="depth_anything_v2", weights=weights))
    assert (export / "transforms.json").read_bytes() == before and not (export / BACKUP).exists()
    assert Capture.load(export).deviations  # still the export it was, loadable


def test_from_depth_needs_a_depth_prior(export):
    with pytest.raises(Exception, match="needs a depth prior on every frame"):
        add_priors(export, PriorRequest(depth="none", normal="from_depth"))
    capture = Capture.load(export)
    assert not capture.has("prior_normal_file_path")
