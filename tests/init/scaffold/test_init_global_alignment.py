"""Global multi-frame alignment: the per-frame scales and shifts of the generator's default priors
recovered on a real synthetic room (exact recovery on the analytic room: tests/init/scaffold/test_init_scaffold.py)."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.data.capture import Capture
from lhgs.init.scaffold.assembly import PlaneScaffold
from lhgs.synth import SynthConfig, generate


@pytest.fixture(scope="module")
def bedroom(tmp_path_factory):
    root = generate("bedroom", tmp_path_factory.mktemp("bed"), SynthConfig(width=80, height=60, frames=24))
    capture = Capture.load(root)
    return capture, PlaneScaffold().run(capture).stats


def _relative_depth_errors(capture, stats):
    """[F] per-frame median relative error of the aligned prior against the recorded affine map,
    after the one global scale (the gauge) that frame 0's prior leaves free."""
    info = capture.scene_info["depth_prior"]
    idx = stats["frame_indices"]
    a, b = np.array(info["scale"])[idx], np.array(info["shift"])[idx]
    logs = []
    for k, i in enumerate(idx):
        prior = capture.prior_depth(i).astype(np.float64)
        ok = prior > 0
        est = stats["frame_scale"][k] * prior[ok] + stats["frame_shift"][k]
        true = (prior[ok] - b[k]) / a[k]  # the prior with its recorded affine map undone: metres
        logs.append(np.log(est / true))
    gauge = np.median(np.concatenate(logs))
    return np.array([np.median(np.abs(v - gauge)) for v in logs]), np.exp(gauge)


def test_default_priors_scales_and_shifts_are_recovered(bedroom):
    capture, stats = bedroom
    errors, gauge = _relative_depth_errors(capture, stats)
    info = capture.scene_info["depth_prior"]
    # The metric scale search (lhgs.init.scaffold.metric_scale) places the global scale from the
    # parallax, whatever frame 0's prior scale (0.57 here, a 43 % error had it set the gauge):
    # within 35 % at 80x60 and 24 frames, where the profile is shallow (pairs of 300 pixels,
    # baselines of 6.5 cm against 3 % prior warps); measured 0.80 here (a 17 % error when the
    # search started from frame 0's scale), 0.92 on the 160x120 48-frame bedroom at `typical`.
    frame0_scale = info["scale"][stats["frame_indices"][0]]
    assert abs(np.log(gauge)) < min(np.log(1.35), abs(np.log(frame0_scale)))
    # Tolerance from the distortion magnitudes: the prior warp reaches lowfreq_rel (3 %) and the
    # per-object offsets 3 cm (about 1 % at 2.5 m); a per-frame affine map cannot undo either, so
    # an aligned frame is off by about their sum on average, and by twice it at worst. The raw
    # per-frame scales span a factor of 4 (0.5-2) and the shifts +-0.5 (20 % of depth): a frame
    # left unaligned, or chained until it collapses, is off by far more.
    warp = info["lowfreq_rel"] + info["object_offset_m"] / 2.5
    assert np.median(errors) < warp
    assert errors.max() < 2.0 * warp
    # Recovered alpha ratios and shifts (prior units), against the recorded ones.
    idx = stats["frame_indices"]
    a, b = np.array(info["scale"])[idx], np.array(info["shift"])[idx]
    ratio = np.array(stats["frame_scale"]) * a / (stats["frame_scale"][0] * a[0])
    assert np.median(np.abs(np.log(ratio))) < 2.0 * warp
    shift_prior_units = np.array(stats["frame_shift"]) / np.array(stats["frame_scale"])
    depth_prior_units = np.array([np.median(capture.prior_depth(i)) for i in idx])
    assert np.median(np.abs(shift_prior_units + b) / depth_prior_units) < 2.0 * warp
