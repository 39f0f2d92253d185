"""The OpenSplat peer's file handling (benchmarks/peers/opensplat.py), without its binary."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from lhgs.cli import main as lhgs_main
from lhgs.data.capture import Capture
from lhgs.init.base import PointCloud
from lhgs.init.ply import write_ply

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "peers" / "opensplat.py"
_SPEC = importlib.util.spec_from_file_location("peer_opensplat", _PATH)
opensplat = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(opensplat)


def _write_gaussian_ply(path: Path, n: int, k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A graphdeco PLY written the way OpenSplat writes it; returns the raw stored values."""
    raw = {
        "means": rng.normal(size=(n, 3)).astype(np.float32),
        "dc": rng.normal(size=(n, 3)).astype(np.float32),
        "rest": rng.normal(size=(n, k, 3)).astype(np.float32),  # [N, K, 3]
        "opacity": rng.normal(size=n).astype(np.float32),
        "log_scales": rng.normal(size=(n, 3)).astype(np.float32) - 3.0,
        "rot": rng.normal(size=(n, 4)).astype(np.float32),
    }
    names = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    names += [f"f_rest_{i}" for i in range(3 * k)] + ["opacity", "scale_0", "scale_1", "scale_2"]
    names += [f"rot_{i}" for i in range(4)]
    rest_channel_major = raw["rest"].transpose(0, 2, 1).reshape(n, 3 * k)  # index c * K + k
    body = np.concatenate([raw["means"], np.zeros((n, 3), np.float32), raw["dc"], rest_channel_major,
                           raw["opacity"][:, None], raw["log_scales"], raw["rot"]], axis=1).astype("<f4")
    header = f"ply\nformat binary_little_endian 1.0\ncomment test\nelement vertex {n}\n"
    header += "".join(f"property float {name}\n" for name in names) + "end_header\n"
    path.write_bytes(header.encode("ascii") + body.tobytes())
    return raw


def test_read_graphdeco_ply(tmp_path: Path) -> None:
    raw = _write_gaussian_ply(tmp_path / "splat.ply", n=7, k=15, rng=np.random.default_rng(0))
    g = opensplat.read_graphdeco_ply(tmp_path / "splat.ply")
    assert g["means"].shape == (7, 3) and g["quats"].shape == (7, 4) and g["scales"].shape == (7, 3)
    assert g["opacities"].shape == (7,) and g["sh0"].shape == (7, 1, 3) and g["shN"].shape == (7, 15, 3)
    np.testing.assert_allclose(g["means"], raw["means"])
    np.testing.assert_allclose(g["sh0"][:, 0], raw["dc"])
    np.testing.assert_allclose(g["shN"], raw["rest"])
    np.testing.assert_allclose(g["scales"], np.exp(raw["log_scales"]), rtol=1e-6)
    np.testing.assert_allclose(g["opacities"], 1 / (1 + np.exp(-raw["opacity"])), rtol=1e-6)
    want_q = raw["rot"] / np.linalg.norm(raw["rot"], axis=1, keepdims=True)
    np.testing.assert_allclose(g["quats"], want_q, rtol=1e-6)  # w x y z, as stored


def test_read_graphdeco_ply_rejects_a_point_cloud(tmp_path: Path) -> None:
    write_ply(tmp_path / "points.ply", PointCloud(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32), None))
    with pytest.raises(ValueError, match="not a graphdeco"):
        opensplat.read_graphdeco_ply(tmp_path / "points.ply")


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth")
    assert lhgs_main(["synth", "playroom", "--res", "32x24", "--frames", "9", "--out", str(out)]) == 0
    return out / "playroom"


def test_prepare_lists_only_train_frames(tmp_path: Path, capture_dir: Path) -> None:
    capture = Capture.load(capture_dir)
    rng = np.random.default_rng(1)
    points = PointCloud(rng.normal(size=(20, 3)).astype(np.float32), rng.uniform(size=(20, 3)).astype(np.float32), None)
    write_ply(tmp_path / "points.ply", points)

    folder = opensplat.prepare(capture_dir, tmp_path / "points.ply", tmp_path / "ns")
    meta = json.loads((folder / "transforms.json").read_text())
    assert meta["camera_model"] == "PINHOLE" and meta["ply_file_path"] == "points.ply"
    assert len(meta["frames"]) == len(capture.train_indices) < len(capture)
    paths = [f["file_path"] for f in meta["frames"]]
    assert paths == sorted(paths)  # OpenSplat sorts by file path: keep capture order
    for i, f in zip(capture.train_indices, meta["frames"]):
        frame = capture.frames[i]
        assert (folder / f["file_path"]).read_bytes() == frame.image_path.read_bytes()
        np.testing.assert_allclose(np.array(f["transform_matrix"]), frame.c2w_gl)
        assert (f["w"], f["h"], f["fl_x"], f["cx"]) == (32, 24, frame.intrinsics.fx, frame.intrinsics.cx)
    # lhgs init's layout (x y z nx ny nz red green blue) is one OpenSplat reads as is.
    assert (folder / "points.ply").read_bytes() == (tmp_path / "points.ply").read_bytes()


def test_prepare_rewrites_other_point_layouts(tmp_path: Path, capture_dir: Path) -> None:
    xyz = np.arange(12, dtype="<f8").reshape(4, 3)
    header = "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
    header += "property double z\nend_header\n"
    (tmp_path / "points.ply").write_bytes(header.encode("ascii") + xyz.tobytes())
    folder = opensplat.prepare(capture_dir, tmp_path / "points.ply", tmp_path / "ns")
    v = opensplat._read_vertices(folder / "points.ply")
    assert v.dtype.names == ("x", "y", "z", "red", "green", "blue") and v.dtype["x"] == np.dtype("<f4")
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], 1), xyz.astype(np.float32))


def test_score_renders_checkpoints_through_the_shared_scoring_path(tmp_path: Path, capture_dir: Path) -> None:
    """A checkpoint's curve row equals scoring the same Gaussians with lhgs's own predictions,
    and its time is the checkpoint's wall time less OpenSplat's startup."""
    import torch

    from lhgs.context.render import Needs
    from lhgs.data.views import load_scene
    from lhgs.eval.metrics.lpips import Unavailable
    from lhgs.eval.predictions import write_predictions
    from lhgs.eval.score import score_views
    from lhgs.model.gaussians import GaussianModel, OptimConfig
    from lhgs.model.ply import write_gaussian_ply
    from lhgs.pose.off import NoPose
    from lhgs.registry import get
    from lhgs.tone.off import NoTone

    capture = Capture.load(capture_dir)
    g = torch.Generator().manual_seed(0)
    n = 300
    centre = torch.as_tensor(capture.frames[0].c2w_gl[:3, 3], dtype=torch.float32)
    params = {"means": centre + torch.randn(n, 3, generator=g), "quats": torch.randn(n, 4, generator=g),
              "scales": torch.full((n, 3), -2.5), "opacities": torch.zeros(n),
              "sh0": torch.rand(n, 1, 3, generator=g), "shN": 0.1 * torch.randn(n, 15, 3, generator=g)}
    write_gaussian_ply(tmp_path / "splat_100.ply", params)
    broken = {k: v.clone() for k, v in params.items()}
    broken["means"] = torch.cat([broken["means"], torch.full((2, 3), float("nan"))])
    for k in ("quats", "scales", "opacities", "sh0", "shN"):
        broken[k] = torch.cat([broken[k], broken[k][:2]])
    write_gaussian_ply(tmp_path / "splat_200.ply", broken)  # two NaN Gaussians, dropped and counted
    checkpoints = [{"step": s, "wall_s": 3.0 + s / 100, "ply": str(tmp_path / f"splat_{s}.ply")} for s in (100, 200)]
    (tmp_path / "checkpoints.json").write_text(json.dumps({"startup_s": 2.5, "checkpoints": checkpoints}))

    curve = opensplat.score(capture_dir, tmp_path, max_width=32).read_text().splitlines()

    test = load_scene(capture, 32, Needs()).test
    model = GaussianModel(params, OptimConfig(), 1.0, 3)
    ref_folder = write_predictions(tmp_path / "ref", test.frame_ids, model, test.cameras, NoPose().build(0),
                                   NoTone().build(len(test.frame_ids)), get("backend", "cpu")(), 3)
    ref = score_views(capture, ref_folder, Unavailable("test"))
    assert curve[0] == "train_s,step,n_gaussians,psnr,ssim,n_nonfinite_dropped"
    rows = [row.split(",") for row in curve[1:]]
    assert [r[:3] + r[5:] for r in rows] == [["1.5000", "100", "300", "0"], ["2.5000", "200", "300", "2"]]
    assert float(rows[0][3]) == pytest.approx(ref["psnr"], abs=1e-4) and rows[1][3] == rows[0][3]
    assert 0.0 < ref["psnr"] < 60.0  # the Gaussians are in view: a real render was scored
