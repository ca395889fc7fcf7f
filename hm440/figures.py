"""PNG figures of a simulation result, in the style of the seed's chapter 5.

``write_figures(result, out_dir)`` writes

* whole-run overview figures like Figs. 5.1-5.9 / 5.59-5.64 (``overview_*.png``):
  actuation (pressures, or torque capacities for the "capacity" actuator variant),
  pump and turbine torque, engine/turbine/vehicle speed, friction torques, planetary
  member speeds, output shaft torque, vehicle acceleration, jerk, friction modes;
* one detail figure per commanded shift like Figs. 5.10-5.18 / 5.66-5.73
  (``shift_<from>-<to>.png``): six stacked panels over the shift window.

Every curve is drawn decimated to the pixel columns of its panel (``decimate``: the
lowest and the highest sample of each column, so every peak stays exactly where it is).
Every time axis carries a dashed line at each shift command, labelled "1-2"
etc.; given the shifts' phases (``phases``: objects with ``t_command``,
``t_torque_start``, ``t_inertia_start`` and ``t_end``, such as the shifts
hm440_metrics.shifts detects) the torque phase and the inertia phase are shaded
and named in a legend below the panels. Units as in the seed: pressures in kPa, speeds in
rad/s, vehicle speed in km/h. The result only needs ``.columns``, ``.data``,
``.column(name)`` and ``.scenario`` (with ``.shifts``, ``.name``,
``.variants``), so tests can pass a small fake.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from hm440_sim.friction import ELEMENTS, MODE_NAMES
from hm440_sim.gearset import GEAR_ELEMENTS

# --------------------------------------------------------------------------- constants

DPI = 120
OVERVIEW_SIZE = (10.0, 5.0)          # inches, one-panel overview figure
PANEL_HEIGHT = 2.6                   # inches per panel in stacked figures
STACK_WIDTH = 10.0                   # inches, stacked figures
MODE_PANEL_HEIGHT = 1.25             # inches per element in the friction-mode figure
MODE_FRAME_HEIGHT = 1.0              # inches of that figure beyond its panels (titles, time axis)
WINDOW_BEFORE = 0.3                  # s of a shift window before the shift start
WINDOW_AFTER = 1.7                   # s of a shift window after the shift start
LOCKUP_MARGIN = 0.3                  # s kept after the last mode change of a shift
PA_PER_KPA = 1.0e3
KMH_PER_MS = 3.6
LEGEND_FONT = "small"
LEGEND_COLUMNS = 3
SHIFT_LINE = {"color": "0.3", "linestyle": "--", "linewidth": 0.9}
SHIFT_LABEL_Y = 0.98                 # axes fraction of the shift label
SECOND_AXIS_COLOR = "tab:green"
PHASE_SPANS = (  # (label, start attribute, end attribute, colour) of the shaded shift phases
    ("torque phase", "t_torque_start", "t_inertia_start", "tab:orange"),
    ("inertia phase", "t_inertia_start", "t_end", "tab:blue"),
)
PHASE_ALPHA = 0.13
LINE_STYLES = ("-", "--", "-.", ":")  # cycled per curve, so coinciding curves stay visible
LINE_WIDTH = 1.3
GRID_ALPHA = 0.4
TITLE_Y = 1.0                        # axes fraction: a panel title just above its frame
TICK_NAME_MARGIN = 0.3               # y-axis units beyond the outer named ticks (friction modes)
POINTS_PER_COLUMN = 2                # a curve keeps its lowest and highest sample per pixel column
DEFAULT_COLUMNS = int(STACK_WIDTH * DPI)  # pixel columns of a panel drawn outside save_stack
# fixed margins instead of a layout engine (inches; default 10 pt text, 12 pt titles)
MARGIN_LEFT = 0.75                   # y tick labels ("1000") and the y label
MARGIN_LEFT_TICK_NAMES = 0.95        # ... the friction modes' named ticks ("capt.-static")
MARGIN_RIGHT = 0.25
MARGIN_RIGHT_TWIN = 0.85             # the second y axis' tick labels and label
MARGIN_TOP = 0.62                    # the figure title and the first panel's title
TITLE_OFFSET = 0.12                  # the figure title's top below the figure's top
PANEL_GAP = 0.42                     # between stacked panels: the lower panel's title
MARGIN_BOTTOM = 0.5                  # time tick labels and the time label
LEGEND_BAND = 0.25                   # ... and below them the legend of the shaded phases
PNG_COMPRESS_LEVEL = 1               # zlib level: files ~15 % larger than at 6, ~30 % less time

# plain Unicode subscripts, not mathtext: its parser costs more than all the other text
ELEMENT_LABELS = {"c1": "C₁", "c2": "C₂", "c3": "C₃", "c4": "C₄", "b12": "B₁₂", "br": "Bᵣ"}
MODE_TICK_LABELS = {0: "open", 1: "in-motion", 2: "capt.-acc.", 3: "capt.-static"}
MEMBER_SPEEDS = (("omega_turbine", "turbine"), ("omega_sun1", "sun-1"),
                 ("omega_carrier1_ring2", "carrier-1 / ring-2"),
                 ("omega_sun2", "sun-2"), ("omega_carrier2_ring1", "carrier-2 / ring-1"))
CONVERTER_TORQUES = (("torque_pump", "pump Tₚ"), ("torque_turbine", "turbine Tₜ"))
ENGINE_SPEEDS = (("omega_engine", "engine"), ("omega_turbine", "turbine"))

assert set(MODE_TICK_LABELS) == set(MODE_NAMES)


# --------------------------------------------------------------------------- data model

@dataclass
class Series:
    label: str
    values: np.ndarray
    step: bool = False


@dataclass
class Panel:
    title: str
    ylabel: str
    series: list
    twin: Optional["Panel"] = None       # drawn on a second y axis
    yticks: dict = field(default_factory=dict)


class _View:
    """A result restricted to a row range; ``column`` returns the sliced column."""

    def __init__(self, result, rows: slice = slice(None)):
        self._result = result
        self._rows = rows

    def column(self, name: str) -> np.ndarray:
        return np.asarray(self._result.column(name))[self._rows]

    @property
    def t(self) -> np.ndarray:
        return self.column("t")


# --------------------------------------------------------------------------- panels

def _series(view: _View, pairs, scale: float = 1.0, step: bool = False) -> list:
    return [Series(label, view.column(col) * scale, step) for col, label in pairs]


def _element_pairs(prefix: str, elements) -> list:
    return [(f"{prefix}_{e}", ELEMENT_LABELS[e]) for e in elements]


def actuation_panel(view: _View, elements, actuator: str) -> Panel:
    if actuator == "capacity":
        return Panel("Torque capacities", "capacity [N·m]",
                     _series(view, _element_pairs("capacity", elements)))
    return Panel("Pressure at clutches and bands", "pressure [kPa]",
                 _series(view, _element_pairs("pressure", elements), 1.0 / PA_PER_KPA))


def friction_torque_panel(view: _View, elements) -> Panel:
    return Panel("Clutch and band torques", "torque [N·m]",
                 _series(view, _element_pairs("torque", elements)))


def converter_torque_panel(view: _View) -> Panel:
    return Panel("Pump and turbine torque", "torque [N·m]", _series(view, CONVERTER_TORQUES))


def engine_speed_panel(view: _View) -> Panel:
    vehicle = Panel("", "vehicle speed [km/h]",
                    _series(view, [("vehicle_speed", "vehicle speed")], KMH_PER_MS))
    return Panel("Engine speed, turbine speed and vehicle speed", "speed [rad/s]",
                 _series(view, ENGINE_SPEEDS), twin=vehicle)


def member_speed_panel(view: _View) -> Panel:
    return Panel("Speed of planetary gear sets and turbine", "speed [rad/s]",
                 _series(view, MEMBER_SPEEDS))


def output_torque_panel(view: _View) -> Panel:
    return Panel("Output torque of final drive (drive shaft)", "torque [N·m]",
                 _series(view, [("torque_output_shaft", "drive shaft Tₛ")]))


def accel_panel(view: _View) -> Panel:
    return Panel("Vehicle acceleration", "acceleration [m/s²]",
                 _series(view, [("vehicle_accel", "acceleration")]))


def jerk_panel(view: _View) -> Panel:
    return Panel("Derivative of acceleration (jerk)", "jerk [m/s³]",
                 _series(view, [("jerk", "jerk")]))


def mode_panel(view: _View, element: str) -> Panel:
    return Panel(f"{ELEMENT_LABELS[element]} friction mode", "",
                 _series(view, [(f"mode_{element}", ELEMENT_LABELS[element])], step=True),
                 yticks=MODE_TICK_LABELS)


# --------------------------------------------------------------------------- decimation

def decimate(t, y, columns: int) -> np.ndarray:
    """Indices of the samples of y(t) worth drawing on ``columns`` pixel columns spanning
    t[0]..t[-1] (t ascending): the first and the last sample and, per column, its lowest
    and its highest (and its first NaN, which breaks the line), in time order. Every peak
    stays exactly where it is; no more than POINTS_PER_COLUMN per column are kept, all of
    them when there are not more samples than that."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    n = y.size
    span = t[-1] - t[0] if n else 0.0
    if n <= POINTS_PER_COLUMN * columns or not span > 0.0:
        return np.arange(n)
    column = np.minimum(((t - t[0]) * (columns / span)).astype(np.intp), columns - 1)
    new_column = np.r_[True, column[1:] != column[:-1]]
    starts = np.flatnonzero(new_column)
    segment = np.cumsum(new_column) - 1          # the column's index among the occupied ones
    with np.errstate(invalid="ignore"):          # an all-NaN column: its NaN is kept below
        lowest = np.fmin.reduceat(y, starts)[segment] == y
        highest = np.fmax.reduceat(y, starts)[segment] == y
    keep = [np.array([0, n - 1])]
    for mask in (lowest, highest, np.isnan(y)):
        hits = np.flatnonzero(mask)
        keep.append(hits[np.r_[True, segment[hits[1:]] != segment[hits[:-1]]]] if hits.size else hits)
    return np.unique(np.concatenate(keep))


def step_points(t, y, columns: int) -> np.ndarray:
    """Indices of the samples a post-step curve needs: the first, each change of value, the
    last (the same drawing exactly); ``decimate``'s when the changes are more than
    POINTS_PER_COLUMN per column (a chattering mode)."""
    y = np.asarray(y)
    changes = np.flatnonzero(y[1:] != y[:-1]) + 1
    if changes.size > POINTS_PER_COLUMN * columns:
        return decimate(t, y, columns)
    return np.unique(np.r_[0, changes, y.size - 1]) if y.size else np.arange(0)


# --------------------------------------------------------------------------- drawing

def shift_label(shift) -> str:
    return f"{shift.from_gear}-{shift.to_gear}"


def _mark_shifts(ax, shifts) -> None:
    lo, hi = ax.get_xlim()
    for shift in shifts:
        if lo <= shift.t <= hi:
            ax.axvline(shift.t, **SHIFT_LINE)
            ax.text(shift.t, SHIFT_LABEL_Y, f" {shift_label(shift)}",
                    transform=ax.get_xaxis_transform(), va="top", ha="left",
                    fontsize=LEGEND_FONT, color=SHIFT_LINE["color"])


def _mark_phases(ax, phases) -> list:
    """Shade each shift's torque and inertia phase; the legend handles of the shaded phases."""
    lo, hi = ax.get_xlim()
    shown = {}
    for phase in phases:
        for label, start, end, color in PHASE_SPANS:
            t0, t1 = getattr(phase, start, np.nan), getattr(phase, end, np.nan)
            if not (np.isfinite(t0) and np.isfinite(t1)) or t1 <= t0 or t1 < lo or t0 > hi:
                continue
            shown[label] = ax.axvspan(max(t0, lo), min(t1, hi), color=color, alpha=PHASE_ALPHA,
                                      linewidth=0, label=label)
    return [shown[label] for label, *_ in PHASE_SPANS if label in shown]


def _plot_series(ax, t, series, columns: int, color=None) -> list:
    """Each series decimated to the axes' pixel columns (``decimate``, ``step_points``), in
    the colour cycle's n-th colour (named, so a reused axes starts the cycle afresh)."""
    handles = []
    for i, s in enumerate(series):
        rows = (step_points if s.step else decimate)(t, s.values, columns)
        handles += ax.plot(t[rows], s.values[rows], label=s.label, color=color or f"C{i}",
                           linewidth=LINE_WIDTH, linestyle=LINE_STYLES[i % len(LINE_STYLES)],
                           drawstyle="steps-post" if s.step else "default")
    return handles


def draw_panel(ax, t, panel: Panel, shifts, phases=(), columns: int = DEFAULT_COLUMNS,
               twin=None) -> list:
    """One time-series subplot: curves (decimated to ``columns`` pixel columns), labels,
    grid, legend, shift and phase markers; ``twin``: the axes for ``panel.twin`` (default a
    new one). Returns the legend handles of the shaded phases."""
    handles = _plot_series(ax, t, panel.series, columns)
    ax.set_xlim(t[0], t[-1])
    ax.set_title(panel.title, y=TITLE_Y)        # placed, not fitted above the tick labels
    ax.set_ylabel(panel.ylabel)
    ax.grid(True, alpha=GRID_ALPHA)
    if panel.yticks:
        ax.set_yticks(list(panel.yticks), list(panel.yticks.values()))
        ax.set_ylim(min(panel.yticks) - TICK_NAME_MARGIN, max(panel.yticks) + TICK_NAME_MARGIN)
    if panel.twin is not None:
        handles += _draw_twin(twin or ax.twinx(), t, panel.twin, columns)
    if len(handles) > 1:
        ax.legend(handles=handles, fontsize=LEGEND_FONT, ncol=LEGEND_COLUMNS, loc="best")
    _mark_shifts(ax, shifts)
    return _mark_phases(ax, phases)


def _draw_twin(twin, t, panel: Panel, columns: int) -> list:
    handles = _plot_series(twin, t, panel.series, columns, color=SECOND_AXIS_COLOR)
    twin.set_ylabel(panel.ylabel, color=SECOND_AXIS_COLOR)
    twin.tick_params(axis="y", colors=SECOND_AXIS_COLOR)
    return handles


def _frame(size, panels, legend: bool) -> dict:
    """Fixed margins (inches, the MARGIN_* constants) as subplots_adjust fractions: no
    layout engine, so the figure is drawn once, when saved."""
    width, height = size
    left = MARGIN_LEFT_TICK_NAMES if any(p.yticks for p in panels) else MARGIN_LEFT
    right = MARGIN_RIGHT_TWIN if any(p.twin is not None for p in panels) else MARGIN_RIGHT
    bottom = MARGIN_BOTTOM + (LEGEND_BAND if legend else 0.0)
    panel_height = (height - MARGIN_TOP - bottom - PANEL_GAP * (len(panels) - 1)) / len(panels)
    return {"left": left / width, "right": 1.0 - right / width, "top": 1.0 - MARGIN_TOP / height,
            "bottom": bottom / height, "hspace": PANEL_GAP / panel_height}


@dataclass
class _Stack:
    """A figure of stacked panels on a shared time axis: its axes and their second y axes."""
    fig: object
    axes: list
    twins: list

    def clear(self) -> None:
        """Remove what a stack drew (curves, markers, texts, legends); keep the axes and
        their ticks, whose making costs more than the drawing."""
        for ax in self.axes + [twin for twin in self.twins if twin is not None]:
            for artist in [*ax.lines, *ax.patches, *ax.texts]:
                artist.remove()
            if ax.get_legend() is not None:
                ax.get_legend().remove()
            ax.relim()
        for legend in list(self.fig.legends):
            legend.remove()


class FigureWriter:
    """Draws stacks on reused figures and writes them as PNG files: one figure per layout
    (size, dpi, which panels have a second y axis or named ticks), cleared and drawn on
    again; each PNG encoded on a thread of its own (Pillow lets go of the GIL while it
    compresses) while the next figure is drawn. ``close`` (or the end of a ``with`` block)
    waits for every file and raises the first failure. matplotlib is imported here, when
    figures are drawn: a figure on its own Agg canvas, no pyplot, no global backend."""

    def __init__(self):
        from concurrent.futures import ThreadPoolExecutor
        self._stacks = {}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hm440-png")
        self._pending = []

    def stack(self, size, dpi: int, panels) -> _Stack:
        """A cleared figure for ``panels``, made on first use of its layout."""
        layout = (tuple(size), dpi, tuple((p.twin is not None, bool(p.yticks)) for p in panels))
        stack = self._stacks.get(layout)
        if stack is not None:
            stack.clear()
            return stack
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(fig)
        axes = list(fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0])
        stack = self._stacks[layout] = _Stack(fig, axes, [ax.twinx() if p.twin is not None else None
                                                          for ax, p in zip(axes, panels)])
        return stack

    def write(self, fig, path: str) -> None:
        """Draw ``fig`` now, write it to ``path`` on the writer's thread."""
        self._pending.append(self._pool.submit(_save_png, _rendered(fig), path, fig.dpi))

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        for pending in self._pending:
            pending.result()

    def __enter__(self) -> "FigureWriter":
        return self

    def __exit__(self, exc_type, *_) -> None:
        if exc_type is None:
            self.close()
        else:                       # the files written so far, and the first error raised
            self._pool.shutdown(wait=True)


def _rendered(fig):
    """The figure drawn (once) as an RGB image: the figure's background is opaque, so
    its alpha channel only costs encoding time."""
    from PIL import Image
    fig.canvas.draw()
    return Image.fromarray(np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]))


def _save_png(image, path: str, dpi: float) -> None:
    image.save(path, format="png", compress_level=PNG_COMPRESS_LEVEL, dpi=(dpi, dpi))


def save_stack(path: str, title: str, t, panels, shifts, size, dpi: int = DPI, phases=(),
               writer: Optional[FigureWriter] = None) -> str:
    """Panels stacked vertically on a shared time axis, saved as a PNG (on ``writer``'s
    figures and thread when given, else on a figure of its own, here and now)."""
    if writer is None:
        with FigureWriter() as own:
            return save_stack(path, title, t, panels, shifts, size, dpi, phases, own)
    stack = writer.stack(size, dpi, panels)
    frame = _frame(size, panels, legend=False)          # the panels' width: no legend changes it
    columns = int(size[0] * (frame["right"] - frame["left"]) * dpi)
    phase_handles = []
    for ax, twin, panel in zip(stack.axes, stack.twins, panels):
        phase_handles = draw_panel(ax, t, panel, shifts, phases, columns, twin) or phase_handles
    stack.fig.subplots_adjust(**_frame(size, panels, legend=bool(phase_handles)))
    stack.axes[-1].set_xlabel("time [s]")
    if phase_handles:
        stack.fig.legend(handles=phase_handles, loc="lower center", ncol=len(phase_handles),
                         fontsize=LEGEND_FONT, frameon=False)
    stack.fig.suptitle(title, y=1.0 - TITLE_OFFSET / size[1], va="top")
    writer.write(stack.fig, path)
    return path


# --------------------------------------------------------------------------- figures

def _variant(result, name: str) -> str:
    variants = result.scenario.variants
    return variants.get(name, "") if isinstance(variants, dict) else getattr(variants, name, "")


def _run_title(result) -> str:
    model = ", ".join(f"{_variant(result, k)} {k}" for k in ("friction", "shaft", "actuator")
                      if _variant(result, k))
    return f"{result.scenario.name} ({model})" if model else result.scenario.name


def overview_panels(view: _View, actuator: str) -> dict:
    """File stem -> single panel, the whole-run figures like Figs. 5.1-5.9."""
    return {
        "overview_actuation": actuation_panel(view, ELEMENTS, actuator),
        "overview_pump_turbine_torque": converter_torque_panel(view),
        "overview_engine_turbine_vehicle_speed": engine_speed_panel(view),
        "overview_friction_torques": friction_torque_panel(view, ELEMENTS),
        "overview_planetary_speeds": member_speed_panel(view),
        "overview_output_torque": output_torque_panel(view),
        "overview_acceleration": accel_panel(view),
        "overview_jerk": jerk_panel(view),
    }


def write_overview(result, out_dir: str, dpi: int = DPI, phases=(), writer=None) -> list:
    view = _View(result)
    title, shifts = _run_title(result), result.scenario.shifts
    paths = [save_stack(os.path.join(out_dir, f"{stem}.png"), title, view.t, [panel], shifts,
                        OVERVIEW_SIZE, dpi, phases, writer)
             for stem, panel in overview_panels(view, _variant(result, "actuator")).items()]
    modes = [mode_panel(view, e) for e in ELEMENTS]
    size = (STACK_WIDTH, MODE_PANEL_HEIGHT * len(modes) + MODE_FRAME_HEIGHT)
    paths.append(save_stack(os.path.join(out_dir, "overview_friction_modes.png"), title, view.t,
                            modes, shifts, size, dpi, phases, writer))
    return paths


def shift_elements(shift) -> tuple:
    """Elements applied in the gear before or after the shift, in ELEMENTS order."""
    involved = {e for gear in (shift.from_gear, shift.to_gear) for e in GEAR_ELEMENTS.get(gear, ())}
    return tuple(e for e in ELEMENTS if e in involved) or ELEMENTS


def shift_window(result, index: int) -> tuple:
    """[t - WINDOW_BEFORE, t + WINDOW_AFTER], stretched to LOCKUP_MARGIN past the last
    friction-mode change of the shift's elements (before the next shift), clipped to the run."""
    t = np.asarray(result.column("t"))
    shifts = result.scenario.shifts
    start = shifts[index].t
    limit = shifts[index + 1].t if index + 1 < len(shifts) else t[-1]
    end = start + WINDOW_AFTER
    span = (t > start) & (t < limit)
    for e in shift_elements(shifts[index]):
        changed = np.flatnonzero(np.diff(np.asarray(result.column(f"mode_{e}"))) != 0) + 1
        changed = changed[span[changed]]
        if changed.size:
            end = max(end, min(t[changed[-1]] + LOCKUP_MARGIN, limit))
    return max(start - WINDOW_BEFORE, t[0]), min(end, t[-1])


def shift_panels(view: _View, elements, actuator: str) -> list:
    return [actuation_panel(view, elements, actuator), member_speed_panel(view),
            friction_torque_panel(view, elements), output_torque_panel(view),
            accel_panel(view), jerk_panel(view)]


def _shift_file(out_dir: str, shift, taken: set) -> str:
    stem = "shift_" + re.sub(r"[^A-Za-z0-9-]", "_", shift_label(shift))
    name, n = stem, 1
    while name in taken:
        n += 1
        name = f"{stem}_{n}"
    taken.add(name)
    return os.path.join(out_dir, f"{name}.png")


def write_shift_figures(result, out_dir: str, dpi: int = DPI, phases=(), writer=None) -> list:
    t = np.asarray(result.column("t"))
    actuator, taken, paths = _variant(result, "actuator"), set(), []
    for index, shift in enumerate(result.scenario.shifts):
        lo, hi = shift_window(result, index)
        rows = slice(int(np.searchsorted(t, lo)), int(np.searchsorted(t, hi, "right")))
        view = _View(result, rows)
        if view.t.size < 2:
            continue
        panels = shift_panels(view, shift_elements(shift), actuator)
        title = f"{_run_title(result)}: {shift_label(shift)} shift at {shift.t:g} s"
        size = (STACK_WIDTH, PANEL_HEIGHT * len(panels))
        paths.append(save_stack(_shift_file(out_dir, shift, taken), title, view.t, panels,
                                result.scenario.shifts, size, dpi, phases, writer))
    return paths


def write_figures(result, out_dir: str, dpi: int = DPI, phases=()) -> list[str]:
    """Write the overview and per-shift PNGs into out_dir; return their paths.
    ``phases``: the shifts' phases to shade (see the module docstring)."""
    os.makedirs(out_dir, exist_ok=True)
    with FigureWriter() as writer:
        return (write_overview(result, out_dir, dpi, phases, writer)
                + write_shift_figures(result, out_dir, dpi, phases, writer))


def save_figure(fig, folder: str, name: str, dpi: int) -> str:
    """Write ``fig`` as ``folder/name`` (PNG) and close it; returns the path."""
    import matplotlib.pyplot as plt
    path = os.path.join(folder, name)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
