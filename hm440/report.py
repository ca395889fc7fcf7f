"""``hm440 report``: shift quality of recorded runs, one table per shift, and the figures.

A run is a bag folder (the stack's recording: speeds, truth and the TCU's gear
topic) or a ``sim`` output folder (trace.csv + summary.json, whose scenario
names the commanded shifts). The gear ratios, element members, detection
thresholds and scoring windows come from the run's own parameter file (the
bag's custom_data, summary.json's ``params_file`` and ``params_overrides``; '' = the packaged one)
unless ``params_file`` overrides it. Shifts are detected from the commanded gear and
the measured speed ratio (quality.detect_shifts); each is scored on the plant's
truth (quality.shift_quality), plus the overshoot and oscillation count of the
oncoming element's torque as Tables 6.2-6.4 report them. Given two runs (open
loop, then closed loop) the tables set them side by side with the percent
reduction, in the form of Tables 6.2-6.4.
"""
from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from hm440_sim import topics
from hm440_sim.columns import COLUMNS, TRACE_COLUMNS, with_jerk
from hm440_sim.scenario import Shift as ScenarioShift

from hm440_metrics.bag import PARAMS_FILE_KEY, PARAMS_OVERRIDES_KEY, BagError, read_metadata
from hm440_metrics.quality import default_scoring, jerk, json_ready, shift_quality, unanswered_pct
from hm440_metrics.shifts import default_detection, default_kinematics, detect_from_speeds, held_per_sample

ROWS = [  # (label, key, format) of a Table 6.2-style comparison
    ("Shift duration (s)", "duration_s", "{:.3f}"),
    ("  fill delay (s)", "delay_s", "{:.3f}"),
    ("  torque phase (s)", "torque_phase_s", "{:.3f}"),
    ("  inertia phase (s)", "inertia_phase_s", "{:.3f}"),
    ("Oncoming torque overshoot (%)", "oncoming_torque_overshoot_pct", "{:.1f}"),
    ("  oscillations (cycles/shift)", "oncoming_torque_oscillations", "{:.0f}"),
    ("Output torque overshoot (%)", "output_torque_overshoot_pct", "{:.1f}"),
    ("  oscillations (cycles/shift)", "output_torque_oscillations", "{:.0f}"),
    ("Acceleration overshoot (%)", "accel_overshoot_pct", "{:.1f}"),
    ("  oscillations (cycles/shift)", "accel_oscillations", "{:.0f}"),
    ("Jerk oscillations (cycles/shift)", "jerk_oscillations", "{:.0f}"),
    ("Peak jerk (m/s^3)", "peak_jerk", "{:.2f}"),
    ("Acceleration peak-to-peak (m/s^2)", "accel_peak_to_peak", "{:.3f}"),
    ("Torque-phase acceleration dip (m/s^2)", "accel_dip", "{:.3f}"),
    ("  below the new gear's level (m/s^2)", "accel_dip_below_settled", "{:.3f}"),
    ("Max. Average Power (MAP)", "map", "{:.4f}"),
    ("  from the off-going let-go", "map_inertia_phase", "{:.4f}"),
    ("VDV", "vdv", "{:.4f}"),
    ("VDV, W_d weighted", "vdv_weighted", "{:.4f}"),
    ("TCU steps missed (%)", "tcu_missed_pct", "{:.1f}"),     # a recorded run only
]


@dataclass
class Run:
    path: str
    columns: list
    data: np.ndarray          # trace columns (COLUMNS + jerk), one row per sample
    gear_cmd: np.ndarray      # commanded/target gear per sample ("" = none)
    name: str
    variants: object = None   # the plant's model variants, where known (sim folders)
    params_file: str = ""     # the plant's parameter YAML (config.params_reference: '' = packaged)
    params_overrides: str = ""  # ... and the overrides over it (ParamTree.overrides_json; '' = none)
    answers: tuple | None = None  # a bag's (state times s, answered by the TCU: bool), per state

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


CDR_STAMP = slice(4, 12)     # a CDR message's bytes after its 4-byte encapsulation header:
                             # a JointState's header stamp (int32 sec, uint32 nanosec) comes first
CDR_LITTLE_ENDIAN = b"\x00\x01"  # the encapsulation's representation id of CDR, little endian
CDR_UINT32 = 4               # bytes of a length field, and the alignment of strings


class _JointStates:
    """(header stamp ns, position) of one topic's CDR-encoded sensor_msgs/JointState
    messages (``positions`` False: the stamp only, an empty position). rclpy decodes the
    first and any unlike it; where it keeps its stamp and position array is then found in
    its bytes, and a later message of the same length and the same bytes apart from the
    stamp up to that array (encoding, frame_id, names, the array's length) has them in the
    same place and is read there: a 1 kHz bag's 80 000 messages in a fraction of rclpy's
    time, whatever encoding the recording's rmw wrote."""

    def __init__(self, path: str, positions: bool = True):
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        self._path, self._decode, self._type, self._positions = path, deserialize_message, JointState, positions
        self._length = self._offset = None

    def __call__(self, m) -> tuple:
        data = m.data
        if (len(data) == self._length and data[:CDR_STAMP.start] == self._encoding
                and data[CDR_STAMP.stop:self._offset] == self._prefix):
            sec, nanosec = struct.unpack_from("<iI", data, CDR_STAMP.start)
            return sec * topics.NS_PER_S + nanosec, np.frombuffer(data, "<f8", self._count, self._offset)
        try:
            msg = self._decode(data, self._type)
        except Exception as exc:       # noqa: BLE001 -- rclpy raises its own RMWError for bad CDR
            raise BagError(f"{self._path}: a {m.topic} message at t = {m.t_ns * 1e-9:.6f} s does not decode as "
                           f"sensor_msgs/JointState ({type(exc).__name__})") from None
        position = np.array(msg.position, dtype=float)
        if self._length is None:
            self._learn(data, msg, position)
        return topics.ns_of_stamp(msg.header.stamp), position if self._positions else position[:0]

    def _learn(self, data: bytes, msg, position: np.ndarray) -> None:
        """Where a message rclpy decoded keeps its stamp (little-endian CDR: bytes CDR_STAMP)
        and its position array (``_place``): later messages like it are read there."""
        try:
            stamp = struct.unpack_from("<iI", data, CDR_STAMP.start)
        except struct.error:
            return
        if data[:len(CDR_LITTLE_ENDIAN)] != CDR_LITTLE_ENDIAN or stamp != (msg.header.stamp.sec,
                                                                           msg.header.stamp.nanosec):
            return
        place = _place(data, position) if self._positions else CDR_STAMP.stop
        if place is None:
            return
        self._length, self._offset, self._count = len(data), place, position.size if self._positions else 0
        self._encoding, self._prefix = data[:CDR_STAMP.start], data[CDR_STAMP.stop:place]


def _place(data: bytes, position: np.ndarray):
    """Offset of a little-endian JointState's position array, or None: after the frame_id
    and the names (CDR strings: uint32 length, bytes, padded to CDR_UINT32) comes the
    array's uint32 length, then its doubles 4 or 8 bytes on (the writer's alignment);
    the offset when exactly one of the two holds ``position`` (rclpy's decoding)."""
    if not position.size:
        return None
    try:
        at = _aligned(CDR_STAMP.stop + CDR_UINT32 + struct.unpack_from("<I", data, CDR_STAMP.stop)[0])  # frame_id
        names, at = struct.unpack_from("<I", data, at)[0], at + CDR_UINT32
        for _ in range(names):
            at = _aligned(at + CDR_UINT32 + struct.unpack_from("<I", data, at)[0])
        count = struct.unpack_from("<I", data, at)[0]
    except struct.error:
        return None
    values = position.astype("<f8").tobytes()
    places = [at + pad for pad in (CDR_UINT32, 2 * CDR_UINT32) if data[at + pad:at + pad + len(values)] == values]
    return places[0] if count == position.size and len(places) == 1 else None


def _aligned(offset: int) -> int:
    """The next CDR_UINT32-aligned offset (the same from the buffer's start or the payload's)."""
    return -(-offset // CDR_UINT32) * CDR_UINT32


def _bag_decoders(path: str) -> dict:
    """Topic -> _JointStates of the topics a bag is scored from: the truth's and the
    gear's positions, the stamps of the states (speeds) and of the TCU's answers."""
    return {topics.TRUTH: _JointStates(path), topics.GEAR: _JointStates(path),
            topics.SPEEDS: _JointStates(path, positions=False),
            topics.PRESSURE_COMMAND: _JointStates(path, positions=False)}


def _from_bag(path: str) -> Run:
    from hm440_metrics.bag import read_bag
    truth, gear, states, answered = {}, {}, set(), set()
    decoders = _bag_decoders(path)
    for m in read_bag(path, topics=list(decoders)):
        stamp_ns, position = decoders[m.topic](m)
        if m.topic in (topics.TRUTH, topics.GEAR):
            (truth if m.topic == topics.TRUTH else gear)[m.t_ns] = position
        else:       # a state (its speeds) and the TCU's answer to it carry the state's stamp
            (states if m.topic == topics.SPEEDS else answered).add(stamp_ns)
    if not truth:
        raise BagError(f"{path}: no {topics.TRUTH} messages to score")
    stamps = sorted(truth)
    widths = {truth[t].size for t in stamps}
    if widths != {len(COLUMNS) - 1}:
        raise BagError(f"{path}: {topics.TRUTH} has {'/'.join(map(str, sorted(widths)))} values, "
                       f"expected {len(COLUMNS) - 1}")
    rows = np.column_stack([np.array(stamps) * 1e-9, np.array([truth[t] for t in stamps])])
    gear_stamps = sorted(gear)
    cmd = held_per_sample(stamps, gear_stamps,
                          [topics.GEAR_BY_CODE.get(int(gear[s][1]), "") for s in gear_stamps])
    custom = read_metadata(path).get("custom_data") or {}
    run = _run(path, rows, cmd, params_file=str(custom.get(PARAMS_FILE_KEY) or ""),
               params_overrides=str(custom.get(PARAMS_OVERRIDES_KEY) or ""))
    if states and answered:         # a bag that recorded the states and the TCU's answers
        order = sorted(states)
        run.answers = (np.array(order) * 1e-9, np.array([s in answered for s in order]))
    return run


def _from_trace(path: str) -> Run:
    from hm440_sim.scenario import load_scenario
    with open(os.path.join(path, "trace.csv")) as handle:
        columns = handle.readline().strip().split(",")
    data = np.loadtxt(os.path.join(path, "trace.csv"), delimiter=",", skiprows=1, ndmin=2)
    with open(os.path.join(path, "summary.json")) as handle:
        summary = json.load(handle)
    scenario = load_scenario(summary["scenario"])
    rows = data[:, [columns.index(c) for c in COLUMNS]]
    # the TCU's own target gear where the run recorded it (a schedule decides the shifts),
    # else the scenario's commanded shifts
    changes = summary.get("gear_commands") or scenario_gear_commands(scenario, float(rows[0, 0]))
    return _run(path, rows, _per_sample(rows[:, 0], changes), scenario.variants, summary.get("params_file") or "",
                json.dumps(summary.get("params_overrides") or {}, sort_keys=True))


def run_from_result(result, name: str) -> Run:
    """A Run of an in-memory simulation (hm440_sim.simulate.SimResult or a closed-loop
    result, whose TCU target gear is used when it has one)."""
    rows = result.data[:, [result.columns.index(c) for c in COLUMNS]]
    t = rows[:, 0]
    target = getattr(result, "target_gear", None) if getattr(result, "tcu", None) is not None else None
    changes = gear_commands(t, target) if target is not None else scenario_gear_commands(result.scenario, t[0])
    return _run(name, rows, _per_sample(t, changes), result.scenario.variants, result.params_file,
                result.params_overrides)


def scenario_gear_commands(scenario, t0: float) -> list:
    """[[t, gear], ...]: the scenario's initial gear from t0, then each commanded shift."""
    first = scenario.shifts[0].from_gear if scenario.shifts else scenario.initial.gear
    return [[t0, first]] + [[s.t, s.to_gear] for s in scenario.shifts]


def _per_sample(t: np.ndarray, changes) -> np.ndarray:
    cmd = np.array([""] * len(t), dtype=object)
    for t_change, gear in changes:
        cmd[t >= t_change] = gear
    return cmd


def gear_commands(t, target_gear_codes) -> list:
    """[[t, gear], ...] at every change of the TCU's target gear (codes of topics.GEAR_CODES),
    the form ``summary.json`` keeps them in."""
    codes = np.asarray(target_gear_codes)
    change = np.r_[0, np.flatnonzero(np.diff(codes) != 0) + 1] if codes.size else []
    return [[float(t[i]), topics.GEAR_BY_CODE.get(int(codes[i]), "")] for i in change]


def _run(path: str, rows: np.ndarray, cmd: np.ndarray, variants=None, params_file: str = "",
         params_overrides: str = "") -> Run:
    accel = rows[:, COLUMNS.index("vehicle_accel")]
    data = with_jerk(rows, jerk(rows[:, 0], accel))
    return Run(path, list(TRACE_COLUMNS), data, cmd, os.path.basename(os.path.normpath(path)), variants, params_file,
               params_overrides)


def load_run(path: str, params_file: str | None = None) -> Run:
    """A bag or sim folder; ``params_file`` overrides the parameter file it names."""
    run = _load(path)
    if params_file is not None:
        run.params_file = params_file
    elif run.params_file and not os.path.isfile(run.params_file):
        named_in = (f"custom_data {PARAMS_FILE_KEY} of its metadata.yaml"
                    if os.path.isfile(os.path.join(path, "metadata.yaml")) else "params_file of its summary.json")
        raise BagError(f"{path}: made with the parameter file {run.params_file} ({named_in}), which is not "
                       "here; give the run's parameter file with --params FILE")
    return run


def _load(path: str) -> Run:
    if os.path.isfile(os.path.join(path, "metadata.yaml")):
        return _from_bag(path)
    if os.path.isfile(os.path.join(path, "trace.csv")) and os.path.isfile(os.path.join(path, "summary.json")):
        return _from_trace(path)
    raise BagError(f"{path}: neither a bag (metadata.yaml) nor a sim output folder (trace.csv, summary.json)")


@dataclass(frozen=True)
class Scoring:
    """What scoring reads of a parameter tree: the gear set, shift detection, the windows."""

    kinematics: object
    detection: object
    windows: object

    @classmethod
    def of_run(cls, run) -> "Scoring":
        """The run's own (its recorded file and overrides; cached per pair)."""
        return cls(default_kinematics(run.params_file, run.params_overrides),
                   default_detection(run.params_file, run.params_overrides),
                   default_scoring(run.params_file, run.params_overrides))

    @classmethod
    def from_params(cls, params) -> "Scoring":
        """From a tree in memory (a study's run: no file read again)."""
        from hm440_metrics.quality import ScoringSettings
        from hm440_metrics.shifts import DetectionSettings
        from hm440_sim.kinematics import Kinematics
        return cls(Kinematics.from_params(params), DetectionSettings.from_params(params),
                   ScoringSettings.from_params(params))


def member_speeds(run, scoring: Scoring | None = None) -> dict:
    """Member speeds (rad/s) of a run, keyed by member name, for slips and the ratio."""
    kinematics = (scoring or Scoring.of_run(run)).kinematics
    members = {m for pair in kinematics.connects.values() for m in pair if m != "case"}
    return {m: run.column(f"omega_{m}") for m in sorted(members | {"turbine", "carrier2_ring1"})}


def detect(run, scoring: Scoring | None = None) -> list:
    """The run's shifts, detected from its commanded gear, member speeds and acceleration."""
    scoring = scoring or Scoring.of_run(run)
    return detect_from_speeds(run.column("t"), run.gear_cmd, member_speeds(run, scoring), run.column("vehicle_accel"),
                              settings=scoring.detection, kinematics=scoring.kinematics)


def score(run: Run, scoring: Scoring | None = None) -> list[dict]:
    """Every shift's quality (hm440_metrics.quality.shift_quality), the oncoming element's
    torque among the signals; ``scoring`` default: the run's own parameters."""
    scoring = scoring or Scoring.of_run(run)
    t = run.column("t")
    results = []
    for shift in detect(run, scoring):
        oncoming = np.abs(run.column(f"torque_{shift.oncoming}")) if shift.oncoming else None
        q = shift_quality(t, run.column("vehicle_accel"), run.column("torque_output_shaft"), shift,
                          extra_signals={"oncoming_torque": oncoming},
                          pre_window=scoring.detection.pre_window, **scoring.windows.keywords())
        if run.answers is not None:     # a recorded run: how much of the shift the TCU missed
            end = q["t_end"] if math.isfinite(q["t_end"]) else q["window_end"]
            q["tcu_missed_pct"] = unanswered_pct(*run.answers, q["t_command"], end)
            q["tcu_missed"] = bool(q["tcu_missed_pct"] > scoring.windows.tcu_missed_warn_pct)
        results.append(q)
    return results


def missed_note(q: dict) -> str:
    """A line flagging a shift the TCU did not answer fully ('' if it did, or if unknown)."""
    if not q.get("tcu_missed"):
        return ""
    return (f"  ! the TCU missed {q['tcu_missed_pct']:.1f} % of its steps during this shift: its quality is the "
            f"starved TCU's, not the controller's")


def _num(value) -> float:
    return math.nan if value is None else value


def reduction_pct(open_value: float, closed_value: float) -> float:
    if not (math.isfinite(open_value) and math.isfinite(closed_value)) or open_value == 0:
        return math.nan
    return 100.0 * (open_value - closed_value) / abs(open_value)


def format_value(fmt: str, value) -> str:
    """``fmt`` of ``value``, or n/a for a missing or non-finite one."""
    return "n/a" if value is None or (isinstance(value, float) and not math.isfinite(value)) else fmt.format(value)


def tables(runs: list[tuple[Run, list[dict]]]) -> str:
    out = []
    if len(runs) == 2:
        (run_a, open_q), (run_b, closed_q) = runs
        for qa in open_q:
            qb = next((q for q in closed_q if (q["from_gear"], q["to_gear"]) == (qa["from_gear"], qa["to_gear"])),
                      None)
            title = f"{qa['from_gear']}-{qa['to_gear']} shift: {run_a.name} vs {run_b.name if qb else '-'} " \
                    f"(reduction: from the first to the second)"
            out += [title, f"{'':36}{run_a.name[:11]:>12}{run_b.name[:11]:>12}{'reduction %':>14}"]
            for label, key, fmt in ROWS:
                a, b = qa.get(key), (qb.get(key) if qb else math.nan)
                out.append(f"{label:36}{format_value(fmt, a):>12}{format_value(fmt, b):>12}"
                           f"{format_value('{:.1f}', reduction_pct(_num(a), _num(b))):>14}")
            out += [f"{note} ({run.name})" for run, q in ((run_a, qa), (run_b, qb or {}))
                    for note in (missed_note(q),) if note]
            out.append("")
        return "\n".join(out)
    if len(runs) == 1:
        for run, qs in runs:
            for q in qs:
                out += [f"{q['from_gear']}-{q['to_gear']} shift at {q['t_command']:.3f} s: {run.name}"]
                out += [f"  {label:36}{format_value(fmt, q.get(key)):>12}" for label, key, fmt in ROWS]
                out += [note for note in (missed_note(q),) if note]
                out.append("")
        return "\n".join(out)
    return side_by_side(runs)


def side_by_side(runs: list[tuple[Run, list[dict]]]) -> str:
    """Any number of runs in one table per shift, a column per run: the k-th a-b shift of
    every run beside the k-th a-b shift of the others (a run without it: '-')."""
    keyed = []
    for _, qs in runs:
        seen, by_key = {}, {}
        for q in qs:
            pair = (q["from_gear"], q["to_gear"])
            seen[pair] = seen.get(pair, 0) + 1
            by_key[pair + (seen[pair],)] = q
        keyed.append(by_key)
    order = []
    for by_key in keyed:
        order += [k for k in by_key if k not in order]
    width = max(12, *(min(len(run.name), 24) + 2 for run, _ in runs))
    out = []
    for key in order:
        out += [f"{key[0]}-{key[1]} shift" + (f" ({key[2]})" if key[2] > 1 else ""),
                f"{'':36}" + "".join(f"{run.name[:24]:>{width}}" for run, _ in runs)]
        for label, name, fmt in ROWS:
            out.append(f"{label:36}" + "".join(
                f"{(format_value(fmt, by_key[key].get(name)) if key in by_key else '-'):>{width}}" for by_key in keyed))
        out += [f"{note} ({run.name})" for (run, _), by_key in zip(runs, keyed) if key in by_key
                for note in (missed_note(by_key[key]),) if note]
        out.append("")
    return "\n".join(out)


def figures(run: Run, shifts: list, out_dir: str) -> list[str]:
    """The seed's chapter-6 figures per shift (pressures, speeds, torques, output torque,
    acceleration, jerk), with the commanded shifts marked and their phases shaded.
    ``shifts``: the run's shifts as ``detect`` finds them (all the figures need: no
    scoring) or as ``score`` scores them (dicts with the same times)."""
    from hm440.figures import write_figures
    phases = [SimpleNamespace(**q) if isinstance(q, dict) else q for q in shifts]
    marked = [ScenarioShift(p.t_command, p.from_gear, p.to_gear) for p in phases]
    scenario = SimpleNamespace(name=run.name, shifts=marked, variants=run.variants or {})
    result = SimpleNamespace(scenario=scenario, columns=run.columns, data=run.data, column=run.column)
    return write_figures(result, out_dir, phases=phases)


def missing_in(path: str) -> dict:
    """{topic: messages sent but not in the bag} of a bag run ({} for a sim folder or a
    bag without the recorder's note): metadata.yaml's counts against SENT_KEY."""
    from hm440_metrics.bagtools import missing_messages, sent_counts
    if not os.path.isfile(os.path.join(path, "metadata.yaml")):
        return {}
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(path).get("topics_with_message_count") or []}
    return missing_messages(sent_counts(path), counts)


def report(paths: list[str], as_json: bool = False, figure_dir: str | None = None,
           params_file: str | None = None) -> str:
    """``params_file``: the parameter YAML for every run instead of the one each names."""
    runs = [(run, score(run)) for run in (load_run(p, params_file) for p in paths)]
    if figure_dir:
        for run, qs in runs:
            figures(run, qs, os.path.join(figure_dir, run.name))
    if as_json:
        return json.dumps(json_ready({run.name: qs for run, qs in runs}), indent=2, allow_nan=False)
    return tables(runs)
