"""The depth and normal priors are what the config and scene_info say they are."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from lhgs.data import Capture
from lhgs.data.prior_depth import fit_affine
from lhgs.synth import SynthConfig, generate
from lhgs.synth.phone.normal_prior import view_rays_gl
from lhgs.synth.phone.prior_levels import with_prior_level

SIZE = dict(width=80, height=60, frames=16)


@pytest.fixture(scope="module")
def noisy(tmp_path_factory) -> Capture:
    # The "good" level: its distortion leaves every frame's affine fit well conditioned, which the
    # scale-tracking test needs (at "typical" a frame of narrow depth range can fit a negative scale).
    cfg = with_prior_level(SynthConfig(**SIZE), "good")
    return Capture.load(generate("living_room", tmp_path_factory.mktemp("priors"), cfg))


@pytest.fixture(scope="module")
def ideal(tmp_path_factory) -> Capture:
    return Capture.load(generate("living_room", tmp_path_factory.mktemp("ideal"), SynthConfig.ideal(**SIZE)))


def away_from_edges(depth: np.ndarray, normal: np.ndarray, margin_px: int) -> np.ndarray:
    """[H, W] pixels more than margin_px from any depth step (> 2 %) or normal crease (> 10 deg)."""
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        step = np.abs(np.diff(depth, axis=axis)) > 0.02 * np.minimum(np.delete(depth, -1, axis),
                                                                     np.delete(depth, 0, axis))
        crease = np.sum(np.diff(normal, axis=axis) ** 2, axis=-1) > (2 * np.sin(np.radians(5))) ** 2
        pad = [(0, 1) if a == axis else (0, 0) for a in range(2)]
        edge |= np.pad(step | crease, pad)
    keep = ~binary_dilation(edge, iterations=margin_px)
    keep[:margin_px], keep[-margin_px:], keep[:, :margin_px], keep[:, -margin_px:] = False, False, False, False
    return keep


def test_ideal_depth_prior_is_exact_depth(ideal):
    for i in range(len(ideal)):
        np.testing.assert_array_equal(ideal.prior_depth(i), ideal.gt_depth(i))
    assert ideal.scene_info["depth_prior"]["scale"] == [1.0] * len(ideal)


def test_depth_prior_recovers_scale_and_shift_within_distortion(noisy):
    info = noisy.scene_info["depth_prior"]
    fitted = []
    for i in range(len(noisy)):
        depth, prior = noisy.gt_depth(i), noisy.prior_depth(i)
        mask = away_from_edges(depth, noisy.gt_normal(i), margin_px=3)
        a, b = fit_affine(prior, depth, "depth", mask)
        a_t, b_t = info["scale"][i], info["shift"][i]
        d = depth[mask]
        # Largest error the distortion can put on a pixel, in metres before scaling; a
        # least-squares line can be off by up to about twice the largest residual at the
        # ends of the depth range, and is much closer in the middle.
        budget = info["lowfreq_rel"] * d.max() + info["object_offset_m"] + 4 * info["noise_rel"] * d.max()
        for z in (d.min(), np.median(d), d.max()):
            assert abs((a * z + b) - (a_t * z + b_t)) <= 2 * a_t * budget, f"frame {i} at z = {z:.2f} m"
        assert abs(a / a_t - 1) <= 2 * budget / (d.max() - d.min())
        fitted.append(a)
    assert np.std(np.log(fitted)) > 0.1, "the scale must differ across frames"
    # The fits track the applied scales frame by frame, not just on average.
    assert np.corrcoef(np.log(fitted), np.log(info["scale"]))[0, 1] > 0.95


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def test_ideal_normal_prior_is_exact(ideal):
    for i in range(len(ideal)):
        assert angle_deg(ideal.prior_normal(i), ideal.gt_normal(i)).max() < 0.05


def test_normal_prior_error_matches_configured_angle(noisy):
    cfg = noisy.scene_info["config"]["normal_prior"]
    rays = view_rays_gl(noisy.frames[0].intrinsics)
    errors = []
    for i in range(len(noisy)):
        prior, gt = noisy.prior_normal(i), noisy.gt_normal(i)
        np.testing.assert_allclose(np.linalg.norm(prior, axis=-1), 1.0, atol=1e-5)
        assert (np.sum(prior * rays, axis=-1) <= 1e-6).all(), "prior normals must face the camera"
        mask = away_from_edges(noisy.gt_depth(i), gt, margin_px=3)
        errors.append(angle_deg(prior[mask], gt[mask]))
    errors = np.concatenate(errors)
    # Flat surfaces: the blur changes nothing, so the error is the Rayleigh noise alone.
    assert np.mean(errors) == pytest.approx(cfg["noise_deg"], rel=0.1)
    assert np.median(errors) == pytest.approx(cfg["noise_deg"] * np.sqrt(np.log(4) * 2 / np.pi), rel=0.1)


def test_depth_prior_with_noise_only_recovers_exact_affine(tmp_path):
    from lhgs.synth import DepthPriorConfig

    cfg = SynthConfig(**{**SIZE, "frames": 8},
                      depth_prior=DepthPriorConfig(lowfreq_rel=0.0, object_offset_m=0.0, edge_blur_sigma_frac=0.0,
                                                   noise_rel=0.005))
    cap = Capture.load(generate("bedroom", tmp_path, cfg))
    info = cap.scene_info["depth_prior"]
    for i in range(len(cap)):
        depth = cap.gt_depth(i).ravel()
        a, b = fit_affine(cap.prior_depth(i).ravel(), depth, "depth", np.ones(depth.shape, bool))
        a_t, b_t = info["scale"][i], info["shift"][i]
        # Zero-mean noise: the fit errs only by the noise's standard error (5 sigma bounds).
        sigma = a_t * info["noise_rel"] * depth.max() / np.sqrt(depth.size)
        z = np.median(depth)
        assert abs((a * z + b) - (a_t * z + b_t)) < 5 * sigma
        assert abs(a - a_t) < 5 * sigma / depth.std()
