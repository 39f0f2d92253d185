"""Tone error: display gains g^(1/2.2) up to any per-channel factor score 0; a known
log offset on one frame gives its closed-form RMSE; biases are averaged in |.|."""

from __future__ import annotations

import numpy as np
import pytest

from lhgs.eval.metrics.tone_metrics import tone_errors


def _true_gains(frames: int, seed: int = 0) -> np.ndarray:
    return np.exp(np.random.default_rng(seed).normal(0.0, 0.4, (frames, 3)))


def test_exact_display_gains_up_to_gauge_score_zero():
    g = _true_gains(30)
    w = g ** (1 / 2.2) * np.array([0.5, 2.0, 1.3])
    out = tone_errors(w, np.zeros_like(w), g)
    assert out["tone_log_gain_rmse"] == pytest.approx(0.0, abs=1e-12)
    assert out["tone_bias_mean_abs"] == 0.0


def test_offset_on_one_frame_gives_its_rmse():
    frames, delta = 10, 0.2
    g = _true_gains(frames, seed=1)
    w = g ** (1 / 2.2)
    w[3, 1] *= np.exp(delta)
    # After removing the frame mean, channel 1 errs by delta (1 - 1/F) on frame 3 and by
    # -delta / F on the other F - 1 frames; channels 0 and 2 are exact.
    sq = (delta * (1 - 1 / frames)) ** 2 + (frames - 1) * (delta / frames) ** 2
    expected = np.sqrt(sq / (3 * frames))
    out = tone_errors(w, np.zeros_like(w), g)
    assert out["tone_log_gain_rmse"] == pytest.approx(expected, rel=1e-12)


def test_bias_mean_abs_and_input_checks():
    g = _true_gains(4)
    b = np.array([[0.1, -0.1, 0.0]] * 4)
    assert tone_errors(g ** (1 / 2.2), b, g)["tone_bias_mean_abs"] == pytest.approx(0.2 / 3)
    with pytest.raises(ValueError, match="gains_display"):
        tone_errors(-g, b, g)
    with pytest.raises(ValueError, match=r"\[F, 3\]"):
        tone_errors(g[:, :2], b[:, :2], g[:, :2])
