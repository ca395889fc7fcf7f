"""ISO 2631-1 frequency weighting W_d (fore-aft / horizontal whole-body vibration).

The standard defines W_d as the product of analog filters (ISO 2631-1:1997, Annex A):

* band limiting, high pass: H_h(s) = s^2 / (s^2 + w1 s / Q1 + w1^2), f1 = 0.4 Hz
* band limiting, low pass:  H_l(s) = w2^2 / (s^2 + w2 s / Q1 + w2^2), f2 = 100 Hz, Q1 = 1/sqrt(2)
* acceleration-velocity transition:
  H_t(s) = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2), f3 = f4 = 2 Hz, Q4 = 0.63
  (W_d has no upward step, H_s = 1).

Each second-order section is discretised at the trace's sample rate with the
bilinear transform pre-warped at its own corner frequency, so every corner sits
exactly where the standard puts it; away from the corners the response follows
the analog one closely up to a good fraction of the Nyquist frequency (tests
compare both at several frequencies). The sections run as scipy.signal.sosfilt,
started in the steady state of the signal's first sample (sosfilt_zi): the
weighted signal does not depend on when the record began.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.signal import sosfilt, sosfilt_zi

F1_HZ, F2_HZ, Q1 = 0.4, 100.0, 1.0 / math.sqrt(2.0)
F3_HZ, F4_HZ, Q4 = 2.0, 2.0, 0.63


def analog_sections():
    """(numerator, denominator, corner rad/s) of each analog section, s-polynomials
    highest power first."""
    w1, w2, w3, w4 = (2 * math.pi * f for f in (F1_HZ, F2_HZ, F3_HZ, F4_HZ))
    return [
        ((1.0, 0.0, 0.0), (1.0, w1 / Q1, w1 * w1), w1),
        ((0.0, 0.0, w2 * w2), (1.0, w2 / Q1, w2 * w2), w2),
        ((0.0, 1.0 / w3, 1.0), (1.0 / (w4 * w4), 1.0 / (Q4 * w4), 1.0), w4),
    ]


def analog_response(f_hz) -> np.ndarray:
    """|W_d| of the standard's analog filter at frequencies f_hz."""
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    h = np.ones_like(s)
    for num, den, _ in analog_sections():
        h = h * np.polyval(num, s) / np.polyval(den, s)
    return np.abs(h)


def digital_sections(fs_hz: float):
    """Biquads (b0, b1, b2, a1, a2) of W_d at sample rate fs_hz (a0 normalised to 1)."""
    sections = []
    for (b2, b1, b0), (a2, a1, a0), corner in analog_sections():
        if corner >= math.pi * fs_hz:
            raise ValueError(f"sample rate {fs_hz} Hz is too low for W_d's {corner / 2 / math.pi:.1f} Hz corner")
        k = corner / math.tan(corner / (2.0 * fs_hz))          # pre-warped bilinear constant
        B = (b2 * k * k + b1 * k + b0, 2.0 * (b0 - b2 * k * k), b2 * k * k - b1 * k + b0)
        A = (a2 * k * k + a1 * k + a0, 2.0 * (a0 - a2 * k * k), a2 * k * k - a1 * k + a0)
        sections.append((B[0] / A[0], B[1] / A[0], B[2] / A[0], A[1] / A[0], A[2] / A[0]))
    return sections


def digital_response(f_hz, fs_hz: float) -> np.ndarray:
    z = np.exp(2j * math.pi * np.asarray(f_hz, dtype=float) / fs_hz)
    h = np.ones_like(z)
    for b0, b1, b2, a1, a2 in digital_sections(fs_hz):
        h = h * (b0 + b1 / z + b2 / z ** 2) / (1.0 + a1 / z + a2 / z ** 2)
    return np.abs(h)


def min_sample_rate_hz() -> float:
    """The lowest sample rate W_d can be discretised at (its 100 Hz corner below Nyquist)."""
    return max(corner for _, _, corner in analog_sections()) / math.pi


def weight_wd(t, accel) -> np.ndarray:
    """W_d-weighted acceleration, from the steady state of the first sample; t uniformly sampled."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(accel, dtype=float)
    if len(t) < 3:
        return x.copy()
    dt = np.diff(t)
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise ValueError("W_d weighting needs uniformly sampled acceleration")
    sos, zi = _wd_filter(1.0 / dt.mean())
    y, _ = sosfilt(sos.copy(), x, zi=zi * x[0])       # scipy's kernel wants a writable buffer
    return y


@functools.lru_cache(maxsize=8)
def _wd_filter(fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """W_d's second-order sections at ``fs_hz`` and their unit-step steady state (sosfilt_zi),
    made once per sample rate (a study scores a thousand runs at one rate); read-only."""
    sos = np.array([[b0, b1, b2, 1.0, a1, a2] for b0, b1, b2, a1, a2 in digital_sections(fs_hz)])
    zi = sosfilt_zi(sos)
    sos.flags.writeable = zi.flags.writeable = False
    return sos, zi
