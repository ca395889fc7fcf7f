"""ISO 2631-1 W_d: the analog definition's known values, and our discretisation against it."""
import math

import numpy as np
import pytest

from hm440_metrics.quality import vdv
from hm440_metrics.weighting import analog_response, digital_response, weight_wd

FS = 1000.0


def wd_by_hand(f):
    """The standard's formulas written out again (Annex A), for one frequency."""
    s = 2j * math.pi * f
    w1, w2, w3, w4, q1, q4 = 2 * math.pi * 0.4, 2 * math.pi * 100, 2 * math.pi * 2, 2 * math.pi * 2, 2 ** -0.5, 0.63
    hh = s * s / (s * s + w1 * s / q1 + w1 * w1)
    hl = w2 * w2 / (s * s + w2 * s / q1 + w2 * w2)
    ht = (1 + s / w3) / (1 + s / (q4 * w4) + (s / w4) ** 2)
    return abs(hh * hl * ht)


@pytest.mark.parametrize("f", [0.1, 0.4, 1.0, 2.0, 4.0, 8.0, 16.0, 31.5, 63.0])
def test_analog_filter_is_the_standards(f):
    assert analog_response([f])[0] == pytest.approx(wd_by_hand(f), rel=1e-12)


# ISO 2631-1:1997 Table 3, W_d weighting factors (x 1000) at one-third-octave centres
ISO_TABLE_3 = {0.5: 853, 1.0: 1011, 2.0: 890, 4.0: 512, 8.0: 253, 16.0: 125, 31.5: 63.2}


@pytest.mark.parametrize("f", ISO_TABLE_3)
def test_analog_filter_reproduces_the_standards_table(f):
    assert 1000 * analog_response([f])[0] == pytest.approx(ISO_TABLE_3[f], rel=0.005)


def test_known_shape_of_wd():
    # flat near 1 between about 0.5 and 2 Hz, falling 1/f above (velocity-proportional)
    assert 0.9 < analog_response([1.0])[0] < 1.1
    assert analog_response([16.0])[0] == pytest.approx(analog_response([8.0])[0] / 2, rel=0.05)
    assert analog_response([0.1])[0] < 0.1


@pytest.mark.parametrize("f", [0.2, 0.4, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
def test_discretised_filter_follows_the_analog_one(f):
    assert digital_response([f], FS)[0] == pytest.approx(analog_response([f])[0], rel=0.02)


def test_corners_are_exact_thanks_to_prewarping():
    # each section is pre-warped at its own corner: at the high-pass (0.4 Hz) and the
    # a-v transition (2 Hz) the whole chain matches the analog filter to rounding
    for f in (0.4, 2.0):
        assert digital_response([f], FS)[0] == pytest.approx(analog_response([f])[0], rel=1e-5)
    # at the 100 Hz band limit (fs / 10) the other sections' warping shows: -3.3 % at 1 kHz
    assert digital_response([100.0], FS)[0] == pytest.approx(analog_response([100.0])[0], rel=0.06)


def test_weighted_sine_has_the_filter_gain():
    t = np.arange(0, 40.0, 1.0 / FS)
    for f in (1.0, 8.0):
        y = weight_wd(t, np.sin(2 * np.pi * f * t))
        steady = t > 20.0
        amplitude = np.sqrt(2 * np.mean(y[steady] ** 2))
        assert amplitude == pytest.approx(analog_response([f])[0], rel=0.02)
        # and the weighted VDV of that sine is the weighted amplitude's (3T/8)^(1/4) law
        w = t[steady]
        assert vdv(w, y[steady]) == pytest.approx(amplitude * (3 * (w[-1] - w[0]) / 8) ** 0.25, rel=0.02)


def test_constant_acceleration_is_removed_by_the_band_limit():
    t = np.arange(0, 60.0, 1.0 / FS)
    y = weight_wd(t, np.ones_like(t))
    assert abs(y[-1]) < 1e-3


def test_non_uniform_sampling_is_refused():
    with pytest.raises(ValueError, match="uniformly"):
        weight_wd(np.array([0.0, 0.001, 0.003, 0.004]), np.zeros(4))


def test_the_weighted_vdv_of_a_shift_does_not_depend_on_where_the_record_began():
    """The same 1-2 PID shift scored from a record that starts at 0 s and from one that
    starts 0.6 s before the command (issue 13, item 10: the zero-state filter gave
    0.597 in shift-12 against 0.331 for the same shift in drive-wot)."""
    from conftest import closed_loop

    from hm440.report import run_from_result, score
    run = run_from_result(closed_loop("shift-12", "pid"), "shift-12")
    (whole,) = score(run)
    late = run.column("t") >= whole["t_command"] - 0.6
    run.data, run.gear_cmd = run.data[late], run.gear_cmd[late]
    (cut,) = score(run)
    assert cut["t_command"] == whole["t_command"]
    assert cut["vdv_weighted"] == pytest.approx(whole["vdv_weighted"], rel=1e-12)
    assert cut["vdv"] == pytest.approx(whole["vdv"], rel=1e-12)


def test_a_steady_signal_weighs_to_zero_from_its_first_sample():
    t = np.arange(0.0, 2.0, 1e-3)
    y = weight_wd(t, np.full_like(t, 1.8))            # a launch at constant acceleration
    assert np.max(np.abs(y)) < 1e-9             # zero-state: a transient of ~1.8 m/s^2
