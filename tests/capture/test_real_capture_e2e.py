"""A real-style capture end to end: a built-in room's images and device poses in NeRFCapture's
layout with its priors dropped, priors made by `lhgs priors` (a tiny random-weight Depth
Anything V2 saved by the test, normals from its depth), then `lhgs train` in the smoke profile."""

from __future__ import annotations

import json
import math

from lhgs.cli import main
from lhgs.data.capture import Capture
from tests.fixtures.phone_exports import write_nerfcapture
from tests.fixtures.tiny_depth_anything import save_tiny_depth_anything
from tests.fixtures.train_scenes import cache_env, one_thread, smoke_capture  # noqa: F401  (autouse fixtures)


def test_a_phone_export_trains_after_lhgs_priors(tmp_path):
    room = Capture.load(smoke_capture(tmp_path / "synth"))
    export = write_nerfcapture(room, tmp_path / "export")
    assert not Capture.load(export).has("prior_depth_file_path")
    weights = save_tiny_depth_anything(tmp_path / "weights")
    assert main(["priors", str(export), "--depth", "depth_anything_v2", "--weights", str(weights)]) == 0
    run = tmp_path / "run"
    assert main(["train", str(export), "--method", "lighthousegs", "--profile", "smoke", "--out", str(run)]) == 0
    results = json.loads((run / "results.json").read_text())
    assert math.isfinite(results["psnr"]) and results["n_gaussians"] > 0
    assert results["prior_sources"]["depth"] == f"depth_anything_v2 (relative, {weights.name})"
    assert results["prior_sources"]["normal"].startswith("from_depth")
