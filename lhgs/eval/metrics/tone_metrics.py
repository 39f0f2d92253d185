"""Error of the learned per-frame tone (gain w_t, bias b_t) against the recorded exposure.

The capture (lhgs/synth/phone/exposure.py) multiplies linear radiance by a per-channel gain g_t
(bias 0) and then sRGB-encodes; the tone module applies I = w_t * render + b_t to
display (sRGB-encoded) values. If sRGB were the pure power law x^(1/2.2), a linear gain
g would be exactly the display gain g^(1/2.2), so log w_t is compared with
(1/2.2) log g_t.

Gauge: a per-channel factor common to all frames can move between the tone and the
Gaussians' colours without changing any image, so both log-gain series have their mean
over frames removed, per channel.

Limits of the approximation: the real sRGB curve's log-log slope is 1 on its linear toe
(below 0.0031308 linear), about 0.65 at 1% linear and about 0.44 near white, so the
best display gain for a given g_t depends on the image's tones (a dark frame wants a
larger exponent than 1/2.2), and clipped highlights do not scale at all; a bias can
also stand in for part of a gain. The RMSE is therefore a comparison between methods
on one capture, not an absolute error with a zero floor.
"""

from __future__ import annotations

import numpy as np

# Exponent of the power law that stands in for the sRGB encoding.
DISPLAY_GAMMA = 1.0 / 2.2


def tone_errors(gains_display, biases, true_gains_linear) -> dict:
    """Tone errors of learned display gains [F, 3] (> 0) and biases [F, 3] (display
    units) against the true linear gains [F, 3] (> 0).

    ``tone_log_gain_rmse``: RMS over frames and channels of the gauge-free difference of
    log w_t and (1/2.2) log g_t, in natural-log units (0.01 is about a 1% gain error).
    ``tone_bias_mean_abs``: mean |b_t| over frames and channels; the capture's bias is 0.
    """
    w = _positive(gains_display, "gains_display")
    g = _positive(true_gains_linear, "true_gains_linear")
    b = np.asarray(biases, dtype=np.float64)
    if not (w.shape == b.shape == g.shape) or w.ndim != 2 or w.shape[1] != 3:
        shapes = f"gains_display {w.shape}, biases {b.shape}, true_gains_linear {g.shape}"
        raise ValueError(f"{shapes}: all must be [F, 3]")
    diff = _centred(np.log(w)) - _centred(DISPLAY_GAMMA * np.log(g))  # [F, 3]
    return {
        "tone_log_gain_rmse": float(np.sqrt(np.mean(diff**2))),
        "tone_bias_mean_abs": float(np.mean(np.abs(b))),
    }


def _centred(log_gains: np.ndarray) -> np.ndarray:
    """[F, 3] minus its per-channel mean over frames: the gauge-free part."""
    return log_gains - log_gains.mean(axis=0, keepdims=True)


def _positive(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(a) & (a > 0)):
        raise ValueError(f"{name} must be finite and > 0 (its log is compared)")
    return a
