"""write_figures on a small synthetic result (no simulation): every PNG is written."""
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from hm440_sim.friction import ELEMENTS
from hm440.figures import (LOCKUP_MARGIN, _shift_file, _View, actuation_panel,
                             shift_elements, shift_window, write_figures)
from hm440_sim.scenario import Shift

SAMPLES = 400
DPI = 40                      # small images keep the test fast
DURATION = 4.0
SHIFTS = [Shift(1.0, "1", "2"), Shift(2.5, "2", "3")]
BASE_COLUMNS = ["t", "omega_engine", "omega_turbine", "omega_sun1", "omega_carrier1_ring2",
                "omega_sun2", "omega_carrier2_ring1", "omega_wheel", "vehicle_speed",
                "vehicle_accel", "jerk", "torque_output_shaft", "torque_transmission_output",
                "torque_turbine", "torque_pump", "torque_indicated", "throttle",
                "manifold_pressure"]
ELEMENT_QUANTITIES = ("pressure", "capacity", "torque", "mode", "slip")


@dataclass
class FakeResult:
    scenario: SimpleNamespace
    columns: list = field(default_factory=list)
    data: np.ndarray = None

    def column(self, name):
        return self.data[:, self.columns.index(name)]


def fake_result(actuator="valve"):
    columns = BASE_COLUMNS + [f"{q}_{e}" for q in ELEMENT_QUANTITIES for e in ELEMENTS]
    t = np.linspace(0.0, DURATION, SAMPLES)
    rng = np.random.default_rng(0)
    data = rng.normal(size=(SAMPLES, len(columns))) * 100.0
    data[:, 0] = t
    for j, name in enumerate(columns):
        if name.startswith("mode_"):
            data[:, j] = np.floor(t + j) % 4      # steps through all four modes
    scenario = SimpleNamespace(name="fake", shifts=SHIFTS,
                               variants=SimpleNamespace(friction="woods", shaft="compliant",
                                                        actuator=actuator))
    return FakeResult(scenario, columns, data)


def check_pngs(paths):
    assert paths
    for path in paths:
        with open(path, "rb") as handle:
            assert handle.read(8).startswith(b"\x89PNG")


def test_write_figures_pngs_and_one_per_shift(tmp_path):
    paths = write_figures(fake_result(), str(tmp_path), dpi=DPI)
    check_pngs(paths)
    names = {p.rsplit("/", 1)[-1] for p in paths}
    assert {"shift_1-2.png", "shift_2-3.png"} <= names
    assert sum(n.startswith("shift_") for n in names) == len(SHIFTS)
    assert "overview_friction_modes.png" in names
    assert all((tmp_path / n).exists() for n in names)


def test_capacity_variant_and_repeated_shift_names(tmp_path):
    """No rendering here: the capacity actuator plots capacities, repeated shifts get suffixes."""
    view = _View(fake_result("capacity"))
    panel = actuation_panel(view, ELEMENTS, "capacity")
    assert "N·m" in panel.ylabel and len(panel.series) == len(ELEMENTS)
    np.testing.assert_array_equal(panel.series[0].values, view.column("capacity_c1"))
    taken = set()
    names = [_shift_file(str(tmp_path), s, taken) for s in (SHIFTS[0], SHIFTS[0], SHIFTS[1])]
    assert [n.rsplit("/", 1)[-1] for n in names] == ["shift_1-2.png", "shift_1-2_2.png",
                                                      "shift_2-3.png"]


def test_shift_window_stretches_to_lockup_and_clips():
    result = fake_result()
    result.scenario.shifts = [Shift(0.2, "1", "2"), Shift(3.5, "2", "3")]
    mode_c2 = result.column("mode_c2")
    mode_c2[:] = 0.0
    mode_c2[result.column("t") >= 2.4] = 3.0          # C2 locks up 2.2 s after the 1-2 start
    for e in ("c1", "b12"):
        result.column(f"mode_{e}")[:] = 3.0
    lo, hi = shift_window(result, 0)
    assert lo == 0.0                                   # clipped to the run's start
    assert abs(hi - (2.4 + LOCKUP_MARGIN)) < 2 * DURATION / SAMPLES
    assert shift_window(result, 1)[1] == DURATION      # clipped to the run's end
    assert shift_elements(SHIFTS[1]) == ("c2", "c3", "b12")


def test_phases_are_shaded_where_they_are_and_named_once(tmp_path):
    import matplotlib.pyplot as plt

    from hm440.figures import PHASE_SPANS, _mark_phases
    phases = [SimpleNamespace(t_command=1.0, t_torque_start=1.05, t_inertia_start=1.2, t_end=1.6),
              # a zero-length torque phase (power-on downshift) and an unfinished shift
              SimpleNamespace(t_command=2.5, t_torque_start=2.6, t_inertia_start=2.6, t_end=float("nan"))]
    fig, ax = plt.subplots()
    ax.set_xlim(0.0, DURATION)
    handles = _mark_phases(ax, phases)
    assert [h.get_label() for h in handles] == [label for label, *_ in PHASE_SPANS]
    # torque phase [1.05, 1.2], inertia phase [1.2, 1.6]; nothing for the second shift
    assert [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches] == \
        [pytest.approx((1.05, 1.2)), pytest.approx((1.2, 1.6))]
    plt.close(fig)
    paths = write_figures(fake_result(), str(tmp_path), dpi=DPI, phases=phases)
    check_pngs(paths)


def _columns_of(t, columns):
    """Pixel column of each sample: ``columns`` equal columns spanning t[0]..t[-1]."""
    return np.minimum(((t - t[0]) / (t[-1] - t[0]) * columns).astype(int), columns - 1)


def test_decimation_keeps_every_peak_and_both_ends():
    """Min/max per pixel column: a one-sample spike and dip in a long series survive
    exactly, each column spans what the whole series spans there, with at most
    POINTS_PER_COLUMN points (one more in the end columns), in time order."""
    from hm440.figures import POINTS_PER_COLUMN, decimate
    n, columns, spike, dip = 200_000, 900, 123_457, 7_001
    t = np.linspace(0.0, 20.0, n)
    y = np.sin(2.0 * np.pi * 1.3 * t) + 1e-3 * np.random.default_rng(1).normal(size=n)
    y[spike], y[dip] = 40.0, -25.0
    rows = decimate(t, y, columns)
    assert rows[0] == 0 and rows[-1] == n - 1
    assert np.all(np.diff(rows) > 0)
    assert spike in rows and dip in rows and y[rows].max() == 40.0 and y[rows].min() == -25.0
    col = _columns_of(t, columns)
    kept = col[rows]
    np.testing.assert_array_equal(np.bincount(kept, minlength=columns) <= POINTS_PER_COLUMN
                                  + np.isin(np.arange(columns), [0, columns - 1]), True)
    for extreme, start in ((np.minimum, np.inf), (np.maximum, -np.inf)):    # each column's range
        whole, drawn = np.full(columns, start), np.full(columns, start)
        extreme.at(whole, col, y)
        extreme.at(drawn, kept, y[rows])
        np.testing.assert_array_equal(drawn, whole)
    short = np.arange(2 * columns)
    np.testing.assert_array_equal(decimate(short, short, columns), short)   # nothing to drop


def test_decimation_breaks_the_line_where_samples_are_missing():
    from hm440.figures import decimate
    t = np.linspace(0.0, 1.0, 50_000)
    y = np.cos(t)
    y[20_000:21_000] = np.nan
    rows = decimate(t, y, 300)
    gap = rows[np.isnan(y[rows])]
    assert gap.size and np.all((gap >= 20_000) & (gap < 21_000))


def test_step_points_draw_the_same_steps():
    """A friction mode (a post-step curve) keeps its changes only; held to the next kept
    sample, they give back every original sample."""
    from hm440.figures import step_points
    t = np.linspace(0.0, 20.0, 20_000)
    mode = np.floor(t / 3.0) % 4
    mode[9_000] = 3.0                                  # one sample in another mode
    rows = step_points(t, mode, 1000)
    assert rows.size == np.count_nonzero(np.diff(mode)) + 2
    held = mode[rows][np.searchsorted(rows, np.arange(t.size), side="right") - 1]
    np.testing.assert_array_equal(held, mode)


def _pixels(path):
    from PIL import Image
    return np.asarray(Image.open(path))


def test_a_reused_figure_draws_what_a_new_one_draws(tmp_path):
    """FigureWriter clears and redraws a figure of the same layout: the second stack on it
    is pixel for pixel the same as on a figure of its own."""
    from hm440.figures import OVERVIEW_SIZE, FigureWriter, friction_torque_panel, member_speed_panel, save_stack
    result = fake_result()
    view = _View(result)
    phases = [SimpleNamespace(t_command=1.0, t_torque_start=1.05, t_inertia_start=1.2, t_end=1.6)]
    first, second = friction_torque_panel(view, ELEMENTS), member_speed_panel(view)
    with FigureWriter() as writer:
        for name, panel in (("first", first), ("reused", second)):
            save_stack(str(tmp_path / f"{name}.png"), "fake", view.t, [panel], SHIFTS, OVERVIEW_SIZE, DPI,
                       phases, writer)
    save_stack(str(tmp_path / "own.png"), "fake", view.t, [second], SHIFTS, OVERVIEW_SIZE, DPI, phases)
    np.testing.assert_array_equal(_pixels(tmp_path / "reused.png"), _pixels(tmp_path / "own.png"))
    assert not np.array_equal(_pixels(tmp_path / "first.png"), _pixels(tmp_path / "reused.png"))


def test_no_plots_does_not_import_matplotlib(tmp_path):
    """matplotlib is imported when figures are drawn: neither by the command line with
    --no-plots nor by importing the figure module."""
    import subprocess
    import sys
    code = ("import sys; from hm440.cli import main; "
            f"code = main(['sim', 'shift-12', '--plant-only', '--no-plots', '--out', {str(tmp_path)!r}]); "
            "print(code, 'matplotlib' in sys.modules); import hm440.figures; print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-3:] == ["0", "False", "False"]
