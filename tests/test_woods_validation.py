"""Physics of the seed's two- and three-shaft clutch examples (sections 4.6, 4.7).

The closed forms below are written out here from the seed's equations, not taken
from hm440_sim.woods_validation, so they check the stepper (box LCP, projection, events)
against the dissertation independently.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hm440_sim import hydraulics
from hm440_sim.config import load_params
from hm440_sim.woods_validation import (ExampleResult, TwoShaftParams, mode_sequence, run_three_shaft,
                                run_two_shaft)

OPEN, IN_MOTION, CAPTURED_ACC, CAPTURED_STATIC = 0, 1, 2, 3
TORQUE_TOL = 1e-6        # N*m, relative to 1 + |T|: the LCP's compliance is ~1e-10


@pytest.fixture(scope="module")
def two():
    return run_two_shaft()


@pytest.fixture(scope="module")
def three():
    return run_three_shaft()


def _subsequence(seq, pattern):
    """Index in ``seq`` after matching ``pattern`` (items are sets of allowed modes), or -1."""
    i = 0
    for allowed in pattern:
        while i < len(seq) and seq[i] not in allowed:
            i += 1
        if i == len(seq):
            return -1
        i += 1
    return i


def _first_capture(r: ExampleResult, k: int) -> int:
    mode = r[f"mode_{k}"]
    return int(np.flatnonzero(mode == CAPTURED_STATIC)[0])


def _static_rows(r: ExampleResult, k: int) -> np.ndarray:
    """Rows where clutch k is captured static with its torque strictly inside the box.

    A row shows the modes settled at the start of its last step and the torques at
    its end; hybrid holds a captured row at its bound from the instant its
    throughput passes the capacity inside a step (break-away), and the next mode
    decision calls it captured accelerating. Such a clipped row may only be the
    last one of a static stretch.
    """
    mode, torque, cap = r[f"mode_{k}"], r[f"torque_{k}"], r[f"capacity_{k}"]
    static = mode == CAPTURED_STATIC
    clipped = static & (np.abs(torque) >= cap * (1.0 - 1e-12))
    for i in np.flatnonzero(clipped):
        assert i + 1 == len(mode) or mode[i + 1] != CAPTURED_STATIC, (k, r.t[i])
    assert clipped.sum() <= 2
    return static & ~clipped


# --------------------------------------------------------------------------- two shafts

def test_two_shaft_mode_sequence(two):
    seq = mode_sequence(two, 1)
    modes = [m for m, _ in seq]
    # in motion -> captured static -> break-away (captured accelerating or in motion)
    assert _subsequence(modes, [{IN_MOTION}, {CAPTURED_STATIC}, {CAPTURED_ACC, IN_MOTION}]) > 0
    t = dict((m, t) for m, t in reversed(seq))   # first start time of each mode
    p = two.params
    assert 0.0 < t[IN_MOTION] < t[CAPTURED_STATIC] < p["valve_release_time"]
    # break-away only after the valve is released, through mode 2 then mode 1
    after = [(m, tt) for m, tt in seq if tt > t[CAPTURED_STATIC]]
    assert after[0][0] == CAPTURED_ACC and after[0][1] > p["valve_release_time"]
    assert after[1][0] == IN_MOTION


def test_two_shaft_capture_speeds_equal(two):
    tol = two.params["capture_tolerance"]
    mode, slip = two["mode_1"], two["slip_1"]
    i = _first_capture(two, 1)
    assert two["slip_1"][i - 1] > tol          # approaching from shaft 1 faster
    assert abs(two["omega_1"][i] - two["omega_2"][i]) < tol
    static = mode == CAPTURED_STATIC
    assert static.sum() > 1000                  # locked for seconds
    assert np.max(np.abs(slip[static])) < tol
    # the speeds stay equal (to the LCP's compliance) while the torque holds them
    assert np.max(np.abs(slip[_static_rows(two, 1)])) < 1e-9
    # the static stretch is one piece: no chatter in and out of capture
    assert np.all(np.diff(np.flatnonzero(static)) == 1)


def test_two_shaft_static_torque_is_eq_4_88(two):
    p = two.params
    i1, i2, b1, b2 = p["inertia_1"], p["inertia_2"], p["damping_1"], p["damping_2"]
    s = _static_rows(two, 1)
    assert s.sum() > 1000
    w = two["omega_1"][s]
    t_in, t_load = two["torque_in"][s], two["torque_load"][s]
    t_f = two["torque_1"][s]
    expected = (i2 * t_in + i1 * t_load + (i1 * b2 - i2 * b1) * w) / (i1 + i2)      # (4.88)
    assert np.max(np.abs(t_f - expected) / (1.0 + np.abs(expected))) < TORQUE_TOL
    assert np.all(np.abs(t_f) < two["capacity_1"][s])
    # the throughput column is the same torque (4.89)
    assert np.allclose(two["throughput_1"][s], t_f, rtol=0, atol=TORQUE_TOL * 100)
    # at capture the friction torque drops from the capacity (in motion) to T_tp
    i = _first_capture(two, 1)
    assert two["mode_1"][i - 1] == IN_MOTION
    assert two["torque_1"][i - 1] == pytest.approx(two["capacity_1"][i - 1], rel=1e-12)
    assert two["torque_1"][i] < 0.3 * two["capacity_1"][i]


def test_two_shaft_woods_logic_outside_capture(two):
    mode, torque, cap = two["mode_1"], two["torque_1"], two["capacity_1"]
    slip, tp = two["slip_1"], two["throughput_1"]
    tol = two.params["capture_tolerance"]
    m1 = mode == IN_MOTION
    # (4.78)-(4.79): T_f = T_d = capacity(mu(dw)) sign(dw) while slipping. An open row
    # (no clamp force at its step's start) carries the same: its capacity is 0 but on
    # the step where the piston reaches the plates.
    assert np.all(np.abs(slip[m1]) > 0)
    m0 = mode == OPEN
    assert np.allclose(torque[m0], cap[m0] * np.sign(slip[m0]), rtol=1e-12, atol=1e-12)
    assert np.count_nonzero(cap[m0]) <= 1
    assert np.allclose(torque[m1], cap[m1] * np.sign(slip[m1]), rtol=1e-12, atol=1e-12)
    # (4.80)-(4.81): captured accelerating carries the capacity in the direction of T_tp
    m2 = mode == CAPTURED_ACC
    assert m2.any()
    assert np.all(np.abs(tp[m2]) >= cap[m2])
    assert np.allclose(torque[m2], cap[m2] * np.sign(tp[m2]), rtol=1e-12)
    # still near capture (the row's slip is at the end of the step that the mode began)
    assert np.all(np.abs(slip[m2]) < 10 * tol)
    assert np.all(np.sign(slip[m2]) == np.sign(tp[m2]))
    # after the break-away shaft 1 (driven) runs ahead of shaft 2
    i_acc = int(np.flatnonzero(m2)[0])
    assert np.all(slip[i_acc + 5:i_acc + 200] > tol)


def test_two_shaft_momentum_continuous_over_capture(two):
    p = two.params
    i1, i2 = p["inertia_1"], p["inertia_2"]
    w1, w2 = two["omega_1"], two["omega_2"]
    mom = two["momentum"]
    assert np.allclose(mom, i1 * w1 + i2 * w2, rtol=1e-13)
    # I1 w1 + I2 w2 changes only by the external impulse (integrated as a state:
    # T_in - T_load - b1 w1 - b2 w2; the friction torque is internal)
    balance = mom - two["impulse_external"]
    i = _first_capture(two, 1)
    jump = np.abs(np.diff(balance[i - 5:i + 5]))
    assert np.max(jump) < 1e-9 * np.max(np.abs(mom))
    assert np.max(np.abs(balance - balance[0])) < 1e-8 * np.max(np.abs(mom))
    # no speed jump at the capture: it is located inside the step, at zero slip, so each
    # shaft's change over that step lies between its change over the steps before and
    # after (its free and its locked acceleration); a reset of the lighter shaft to the
    # heavier's speed at the row's slip (0.39 rad/s here) would fall outside
    for w in (w1, w2):
        before, during, after = w[i - 1] - w[i - 2], w[i] - w[i - 1], w[i + 1] - w[i]
        assert min(before, after) - 1e-9 <= during <= max(before, after) + 1e-9
    # the inelastic capture removes (almost) no energy: the event put it at zero slip
    assert 0.0 <= two.stats["energy_reset"] < 1e-6


def test_capture_projection_conserves_momentum():
    """Start captured with a slip inside the tolerance: the projection (not a reset of the
    lighter shaft to the heavier one's speed, which would add I2*dw) keeps I1 w1 + I2 w2."""
    hp = hydraulics.params_from_config(
        load_params().section("hydraulics"),
        load_params().section("friction").sub("elements").sub("c2").number("area"))
    full = hydraulics.stroke_at_pressure(hp, hp.line_pressure)
    dw = 0.9e-3                                             # < capture tolerance (1e-3 rad/s)
    p = replace(TwoShaftParams(), omega_1_initial=100.0, omega_2_initial=100.0 - dw,
                stroke_initial=full)
    dt = 5e-4
    r = run_two_shaft(p, duration=4 * dt, time_step=dt, output_step=dt)
    assert r["mode_1"][0] == CAPTURED_STATIC
    assert r["slip_1"][0] == pytest.approx(0.0, abs=1e-9)
    i1, i2, b1, b2 = p.inertia_1, p.inertia_2, p.damping_1, p.damping_2
    p0 = i1 * p.omega_1_initial + i2 * p.omega_2_initial
    # one step of the locked pair: d/dt (I w) = T_in - T_load - (b1 + b2) w, w(0) = p0/(I1+I2)
    w0 = p0 / (i1 + i2)
    a, c = (p.torque_in - p.torque_load) / (i1 + i2), (b1 + b2) / (i1 + i2)
    w_exact = a / c + (w0 - a / c) * np.exp(-c * dt)
    assert r["omega_1"][0] == pytest.approx(w_exact, rel=1e-12)
    assert r["momentum"][0] == pytest.approx((i1 + i2) * w_exact, rel=1e-12)
    reset = i2 * (p.omega_1_initial - p.omega_2_initial)    # what the seed's reset would add
    assert abs(r["momentum"][0] - (i1 + i2) * w_exact) < 1e-6 * reset
    # the impact's energy loss: 1/2 I1 I2 / (I1 + I2) dw^2
    assert r.stats["energy_reset"] == pytest.approx(0.5 * i1 * i2 / (i1 + i2) * dw ** 2, rel=1e-6)


def test_two_shaft_energy_balance(two):
    ke = two["kinetic_energy"]
    src, damp, clutch, reset = (two["work_sources"], two["work_damping"], two["work_clutch"],
                                two["energy_reset"])
    lhs = ke - ke[0]
    rhs = (src - src[0]) - (damp - damp[0]) - (clutch - clutch[0]) - (reset - reset[0])
    assert np.max(np.abs(lhs - rhs)) < 1e-6 * np.max(np.abs(src - src[0]))
    assert np.all(np.diff(clutch) >= -1e-12)     # friction only ever dissipates


# --------------------------------------------------------------------------- three shafts

def test_three_shaft_both_clutches_capture(three):
    p = three.params
    seq1 = [m for m, _ in mode_sequence(three, 1)]
    seq2 = [m for m, _ in mode_sequence(three, 2)]
    assert _subsequence(seq1, [{IN_MOTION}, {CAPTURED_STATIC}, {CAPTURED_ACC, IN_MOTION}]) > 0
    assert _subsequence(seq2, [{IN_MOTION}, {CAPTURED_STATIC}]) > 0
    t1 = dict((m, t) for m, t in reversed(mode_sequence(three, 1)))
    t2 = dict((m, t) for m, t in reversed(mode_sequence(three, 2)))
    assert t1[CAPTURED_STATIC] < p["valve_2_open_time"] < t2[IN_MOTION] < t2[CAPTURED_STATIC]
    assert t2[CAPTURED_STATIC] < p["valve_1_release_time"] < t1[CAPTURED_ACC]
    tol = p["capture_tolerance"]
    for k in (1, 2):
        s = three[f"mode_{k}"] == CAPTURED_STATIC
        assert np.max(np.abs(three[f"slip_{k}"][s])) < tol
        inside = _static_rows(three, k)
        assert np.max(np.abs(three[f"slip_{k}"][inside])) < 1e-9
        assert np.all(np.abs(three[f"torque_{k}"][inside]) < three[f"capacity_{k}"][inside])
    # clutch 1 breaks away when its pressure is released: shaft 1 runs ahead
    assert three["slip_1"][-1] > 10.0 and three["mode_1"][-1] == OPEN
    assert three["mode_2"][-1] == CAPTURED_STATIC


def test_three_shaft_static_torques(three):
    p = three.params
    i1, i2, i3 = p["inertia_1"], p["inertia_2"], p["inertia_3"]
    m1, m2 = three["mode_1"].copy(), three["mode_2"].copy()
    # clipped break-away rows (see _static_rows) are not captured static
    m1[(m1 == CAPTURED_STATIC) & ~_static_rows(three, 1)] = CAPTURED_ACC
    m2[(m2 == CAPTURED_STATIC) & ~_static_rows(three, 2)] = CAPTURED_ACC
    t_in, t_load = three["torque_in"], three["torque_load"]
    tf1, tf2 = three["torque_1"], three["torque_2"]

    def close(actual, expected):
        return np.max(np.abs(actual - expected) / (1.0 + np.abs(expected))) < TORQUE_TOL

    # both captured static: (4.98)-(4.99), T = -B^-1 A (T_in, T_load)
    both = (m1 == CAPTURED_STATIC) & (m2 == CAPTURED_STATIC)
    assert both.sum() > 500
    A = np.array([[1 / i1, 0.0], [0.0, -1 / i3]])                                # (4.96)
    B = np.array([[-(1 / i1 + 1 / i2), 1 / i2], [1 / i2, -(1 / i2 + 1 / i3)]])     # (4.97)
    expected = -np.linalg.solve(B, A @ np.vstack([t_in[both], t_load[both]]))
    assert close(tf1[both], expected[0]) and close(tf2[both], expected[1])
    # with (4.90)-(4.92) that is: every shaft has the same acceleration
    acc = (t_in[both] + t_load[both]) / (i1 + i2 + i3)
    assert np.allclose((t_in[both] - tf1[both]) / i1, acc, rtol=1e-6, atol=1e-6)
    assert np.allclose((tf2[both] + t_load[both]) / i3, acc, rtol=1e-6, atol=1e-6)

    # only clutch 1 static (Table 4.5 cases 7, 8): (4.100), T_f2 from its own mode
    only1 = (m1 == CAPTURED_STATIC) & (m2 != CAPTURED_STATIC)
    assert (only1 & (m2 == IN_MOTION)).sum() > 100 and (only1 & (m2 == OPEN)).sum() > 100
    assert close(tf1[only1], i2 / (i1 + i2) * t_in[only1] + i1 / (i1 + i2) * tf2[only1])
    # only clutch 2 static (cases 3, 6, and C1 open): (4.101)
    only2 = (m2 == CAPTURED_STATIC) & (m1 != CAPTURED_STATIC)
    assert (only2 & (m1 == IN_MOTION)).sum() > 20 and (only2 & (m1 == OPEN)).sum() > 100
    assert close(tf2[only2], i3 / (i2 + i3) * tf1[only2] - i2 / (i2 + i3) * t_load[only2])
    # the recorded throughput columns agree wherever the clutch is static
    for k, s in ((1, m1 == CAPTURED_STATIC), (2, m2 == CAPTURED_STATIC)):
        assert close(three[f"throughput_{k}"][s], three[f"torque_{k}"][s])


def test_three_shaft_momentum_and_energy(three):
    t, mom = three.t, three["momentum"]
    # (4.90)-(4.92) summed: d/dt (I1 w1 + I2 w2 + I3 w3) = T_in + T_load, through every
    # capture and break-away of both clutches
    balance = mom - three["impulse_external"]
    assert np.max(np.abs(balance - balance[0])) < 1e-9 * np.max(np.abs(mom))
    ext = three["torque_in"] + three["torque_load"]
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (ext[1:] + ext[:-1]) * np.diff(t))])
    assert np.max(np.abs((mom - mom[0]) - impulse)) < 1e-6 * np.max(np.abs(mom))
    ke = three["kinetic_energy"]
    rhs = ((three["work_sources"] - three["work_sources"][0])
           - (three["work_clutch"] - three["work_clutch"][0])
           - (three["energy_reset"] - three["energy_reset"][0]))
    assert np.max(np.abs((ke - ke[0]) - rhs)) < 1e-6 * np.max(ke)


# --------------------------------------------------------------------------- both

def test_no_nan(two, three):
    for r in (two, three):
        assert np.all(np.isfinite(r.data)), r.name
        assert r.stats["lcp_fallbacks"] == 0
        assert r.data.shape[0] == int(round(r.t[-1] / r.params["output_step"]))


def test_mode_sequence_helper():
    cols = ("t", "mode_1")
    data = np.array([[0.1, 0], [0.2, 1], [0.3, 1], [0.4, 3], [0.5, 2], [0.6, 1]], dtype=float)
    r = ExampleResult("x", cols, data, {}, {})
    assert mode_sequence(r, 1) == [(0, 0.1), (1, 0.2), (3, 0.4), (2, 0.5), (1, 0.6)]
    assert mode_sequence(r, "mode_1") == mode_sequence(r, 1)

