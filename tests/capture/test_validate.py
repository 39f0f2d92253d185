"""`lhgs validate`: every broken capture is rejected with one line naming file, key and value."""

import json
from pathlib import Path

import numpy as np
import pytest

from lhgs.cli import EXIT_BAD_INPUT, main
from lhgs.data.validate import validate_capture
from lhgs.errors import CaptureError
from tests.fixtures.capture_factory import H, W, make_capture


def edit_json(root: Path, change) -> None:
    path = root / "transforms.json"
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))


def set_frame(i, key, value):
    return lambda root: edit_json(root, lambda m: m["frames"][i].__setitem__(key, value))


def scaled_pose(root):
    edit_json(root, lambda m: m["frames"][2].__setitem__("transform_matrix", (2.0 * np.eye(4)).tolist()))


def nan_pose(root):
    def change(m):
        m["frames"][1]["transform_matrix"][0][3] = float("nan")

    # json.dumps writes NaN as a bare token, which Python's json reads back: the loader must catch it.
    edit_json(root, change)


def drop(i, key):
    return lambda root: edit_json(root, lambda m: m["frames"][i].pop(key))


def top(key, value):
    return lambda root: edit_json(root, lambda m: m.__setitem__(key, value))


def drop_top(key):
    return lambda root: edit_json(root, lambda m: m.pop(key))


def write_file(rel, data: bytes):
    return lambda root: (root / rel).write_bytes(data)


def save_npy(rel, arr):
    return lambda root: np.save(root / rel, arr)


def remove(rel):
    return lambda root: (root / rel).unlink()


def nan_prior(root):
    arr = np.load(root / "priors/depth/0003.npy")
    arr[2, 2] = np.nan
    np.save(root / "priors/depth/0003.npy", arr)


def wrong_size_image(root):
    import cv2

    cv2.imwrite(str(root / "images/0004.png"), np.zeros((H + 1, W, 3), np.uint8))


def inverse_prior(row: int, col: int, value: float):
    """Declare the priors inverse-space (affine in 1/z), valid, then set one pixel of frame 3's."""

    def breaker(root):
        edit_json(root, lambda m: m.__setitem__("prior_depth_space", "inverse"))
        for path in (root / "priors/depth").glob("*.npy"):
            np.save(path, 1.0 / np.load(path))
        arr = np.load(root / "priors/depth/0003.npy")
        arr[row, col] = value
        np.save(root / "priors/depth/0003.npy", arr)

    return breaker


def bad_split(root):
    def change(m):
        for i, f in enumerate(m["frames"]):
            f["split"] = "val" if i == 3 else "train"

    edit_json(root, change)


def all_test(root):
    edit_json(root, lambda m: [f.__setitem__("split", "test") for f in m["frames"]])


# (name, how to break the capture, file named, key named, value named)
CASES = [
    ("missing transforms.json", remove("transforms.json"), "transforms.json", "<file>", "transforms.json"),
    ("invalid json", write_file("transforms.json", b"{not json"), "transforms.json", "<json>", "Expecting"),
    ("empty frame list", top("frames", []), "transforms.json", "frames", "[]"),
    ("missing image", remove("images/0003.png"), "transforms.json", "frames[3].file_path", "images/0003.png"),
    ("wrong image size", wrong_size_image, "0004.png", "frames[4].file_path", f"{W}x{H + 1}"),
    ("unreadable png", write_file("images/0005.png", b"\x89PNG garbage"), "0005.png", "frames[5].file_path",
     "0005.png"),
    ("non-rigid matrix", scaled_pose, "transforms.json", "frames[2].transform_matrix", "2.0"),
    ("non-finite matrix", nan_pose, "transforms.json", "frames[1].transform_matrix", "nan"),
    ("3x4 matrix", set_frame(6, "transform_matrix", np.eye(4)[:3].tolist()), "transforms.json",
     "frames[6].transform_matrix", "(3, 4)"),
    ("missing transform_matrix", drop(7, "transform_matrix"), "transforms.json", "frames[7].transform_matrix", "None"),
    ("missing focal length", drop_top("fl_x"), "transforms.json", "fl_x", "None"),
    ("negative focal length", top("fl_y", -7.0), "transforms.json", "fl_y", "-7.0"),
    ("fractional width", top("w", 8.5), "transforms.json", "w", "8.5"),
    ("prior of the wrong size", save_npy("priors/depth/0002.npy", np.ones((H, W + 2), np.float32)), "0002.npy",
     "frames[2].prior_depth_file_path", f"{W + 2}x{H}"),
    ("NaN in a prior", nan_prior, "0003.npy", "frames[3].prior_depth_file_path", "1 non-finite"),
    ("normal map with 2 channels", save_npy("priors/normal/0001.npy", np.ones((H, W, 2), np.float32)), "0001.npy",
     "frames[1].prior_normal_file_path", "(6, 8, 2)"),
    ("non-unit normals", save_npy("normal/0002.npy", np.full((H, W, 3), 0.9, np.float32)), "0002.npy",
     "frames[2].normal_file_path", "|n| = 1.559"),
    ("corrupt npy", write_file("depth/0001.npy", b"not an array"), "0001.npy", "frames[1].depth_file_path", "0001.npy"),
    ("missing prior file", remove("priors/depth/0006.npy"), "transforms.json", "frames[6].prior_depth_file_path",
     "priors/depth/0006.npy"),
    ("bad split", bad_split, "transforms.json", "frames[3].split", "val"),
    ("no training frame", all_test, "transforms.json", "frames[*].split", "no train frame"),
    ("bad exposure", set_frame(2, "exposure", {"gain": [1, 1], "bias": [0, 0, 0]}), "transforms.json",
     "frames[2].exposure.gain", "[1, 1]"),
    ("unknown camera model", top("camera_model", "FISHEYE"), "transforms.json", "camera_model", "FISHEYE"),
    ("unknown prior_depth_space", top("prior_depth_space", "disparity"), "transforms.json", "prior_depth_space",
     "disparity"),
    ("negative inverse prior", inverse_prior(1, 2, -0.25), "0003.npy", "frames[3].prior_depth_file_path",
     "-0.25 at pixel (2, 1)"),
    ("zero inverse prior on a true depth", inverse_prior(4, 5, 0.0), "0003.npy", "frames[3].prior_depth_file_path",
     "0 at pixel (5, 4)"),
]


@pytest.mark.parametrize("name,breaker,file,key,value", CASES, ids=[c[0] for c in CASES])
def test_broken_capture_is_rejected_with_file_key_and_value(tmp_path, name, breaker, file, key, value):
    make_capture(tmp_path)
    breaker(tmp_path)
    with pytest.raises(CaptureError) as info:
        validate_capture(tmp_path)
    message = str(info.value)
    assert file in info.value.file, message
    assert info.value.key == key, message
    assert value in message, message


def test_cli_prints_one_line_and_exits_2_on_bad_capture(tmp_path, capsys):
    make_capture(tmp_path)
    nan_prior(tmp_path)
    assert main(["validate", str(tmp_path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "0003.npy" in err[0] and "prior_depth_file_path" in err[0]
    assert "Traceback" not in err[0]


def test_cli_summary_of_a_valid_capture(tmp_path, capsys):
    make_capture(tmp_path, n_frames=9)
    assert main(["validate", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "9 (7 train, 2 test), 8x6" in out
    assert "prior_depth: all frames" in out and "ground-truth poses: all frames" in out


def test_validation_leaves_the_capture_untouched(tmp_path):
    make_capture(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    nan_prior(tmp_path)
    before[tmp_path / "priors/depth/0003.npy"] = (tmp_path / "priors/depth/0003.npy").read_bytes()
    with pytest.raises(CaptureError):
        validate_capture(tmp_path)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
