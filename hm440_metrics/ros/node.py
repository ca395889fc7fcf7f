"""``hm440-metrics``: records every topic into a rosbag2 MCAP bag and scores every shift.

Recording: subscribes (serialized, no decoding) to every topic in the graph --
the hm440 topics at once, anything else as it appears -- and writes each message
as it arrives into ``bag_dir`` (hm440_metrics.bag: chunks flushed as they fill,
so a killed recorder loses at most the last chunk). The log time is the
message's own stamp (header stamp, or /clock's time), so lockstep bags are the
same run after run; messages without a stamp get the latest /clock's time.

Scoring: shifts are detected (hm440_metrics.shifts) from the TCU's target gear
(/hm440/gear) and the plant's truth (/hm440/truth: member speeds -- the speed
ratio and the elements' slips -- and the vehicle acceleration), as ``hm440
report`` does on the bag, sensor faults or not; when a shift has settled its
quality (hm440_metrics.quality.shift_quality: duration, peak jerk, output-torque
overshoot, MAP, VDV, ...), on the truth's acceleration and output-shaft torque, is
published on
/hm440/shift_quality as one DiagnosticStatus with every metric as a KeyValue,
and all of them are written to ``bag_dir``/shift_quality.json at shutdown.
"""
from __future__ import annotations

import importlib
import json
import math
import os
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from hm440_sim import topics
from hm440_sim.config import params_reference
from hm440_sim.jit import arithmetic_platform
from hm440_sim.kinematics import Kinematics
from hm440_ros.common import (ERROR, OK, WARN, Health, declare, declare_params_tree, publisher,
                              serialize_deterministic, stamp_from_ns, steady_clock, with_sim_time)

from hm440_metrics.bag import PARAMS_FILE_KEY, PARAMS_OVERRIDES_KEY, PLATFORM_KEY, BagWriter
from hm440_metrics.ros.recorder import TopicRecorder
from hm440_metrics.quality import ScoringSettings, json_ready, shift_quality
from hm440_metrics.shifts import DetectionSettings, detect_from_speeds, held_per_sample

KNOWN_TOPICS = {
    topics.CLOCK: "rosgraph_msgs/msg/Clock",
    topics.SPEEDS: "sensor_msgs/msg/JointState",
    topics.DRIVER: "sensor_msgs/msg/JointState",
    topics.TRUTH: "sensor_msgs/msg/JointState",
    topics.PRESSURE_COMMAND: "sensor_msgs/msg/JointState",
    topics.GEAR: "sensor_msgs/msg/JointState",
    topics.TORQUE_ESTIMATE: "sensor_msgs/msg/JointState",
    topics.SHIFT_EVENT: "std_msgs/msg/String",
    topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
SCORED_TOPICS = (topics.TRUTH, topics.GEAR)     # both sensor_msgs/JointState
I_SPEEDS = [topics.TRUTH_INDEX[f"omega_{name}"] for name in topics.SPEED_NAMES]
SCORE_PERIOD_S = 0.5
WEIGHTING_MODULE = "hm440_metrics.weighting"
I_ACCEL, I_TORQUE = topics.TRUTH_INDEX["vehicle_accel"], topics.TRUTH_INDEX["torque_output_shaft"]


class MetricsNode(Node):
    drain_on_stop = True        # take what is still queued before closing the bag

    def __init__(self, **node_kwargs):
        super().__init__("hm440_metrics", **with_sim_time(node_kwargs))
        self.bag_dir = declare(self, "bag_dir", "", "folder for the MCAP bag ('' = do not record)")
        compression = declare(self, "compression", "none", "chunk compression", choices=("none", "zstd", "lz4"))
        # the plant's truth: gear ratios, element members, detection thresholds and scoring
        # windows, read before the stream starts; the bag notes the file and the overrides
        tree = declare_params_tree(self, "the plant's truth (for scoring)")
        self.health = Health(self, "hm440_metrics")
        self.kinematics, self.detection = Kinematics.from_params(tree), DetectionSettings.from_params(tree)
        self.scoring = ScoringSettings.from_params(tree)
        self.bag = BagWriter(self.bag_dir, compression=compression, serialize=serialize_deterministic,
                             custom_data={PARAMS_FILE_KEY: params_reference(tree.path),
                                          PARAMS_OVERRIDES_KEY: tree.overrides_json,
                                          PLATFORM_KEY: arithmetic_platform()}) if self.bag_dir else None
        self.published = 0
        self.out_of_order = 0
        self.samples = {"t": [], "speeds": [], "accel": [], "torque": [], "t_gear": [], "gear": []}
        self.score_failures = 0
        self.scored: dict[float, dict] = {}
        self.pub_quality = publisher(self, DiagnosticArray, topics.SHIFT_QUALITY)
        # its own output is written straight into the bag, not received back
        if self.bag:
            self.bag.add_topic(topics.SHIFT_QUALITY, "diagnostic_msgs/msg/DiagnosticArray")
        self.recorder = TopicRecorder(self, self.bag, None, known=KNOWN_TOPICS, listener=self.on_message)
        self.recorder.skip(topics.SHIFT_QUALITY, "diagnostic_msgs/msg/DiagnosticArray")
        self.create_timer(SCORE_PERIOD_S, self.score_now, clock=steady_clock())
        self.closed = False
        self.cpu_start, self.wall_start = time.process_time(), time.perf_counter()
        # scipy.signal (the W_d weighting of the scoring, 0.6 s to import) loads while the node
        # waits for the stack to start, not on its start-up path nor at the first shift
        threading.Thread(target=importlib.import_module, args=(WEIGHTING_MODULE,), daemon=True).start()
        self.health.set(OK, "recording" if self.bag else "scoring (no bag)", bag_dir=self.bag_dir)

    def on_message(self, name: str, type_name: str, data: bytes, t_ns: int):
        if name not in SCORED_TOPICS:
            return
        msg = deserialize_message(data, JointState)
        t = t_ns * 1e-9
        if name == topics.TRUTH:
            if len(msg.position) != len(topics.TRUTH_NAMES) or not self.in_order(name, t, self.samples["t"]):
                return
            row = msg.position
            self.samples["t"].append(t)
            self.samples["speeds"].append([row[i] for i in I_SPEEDS])
            self.samples["accel"].append(float(row[I_ACCEL]))
            self.samples["torque"].append(float(row[I_TORQUE]))
        elif len(msg.position) >= 2 and math.isfinite(msg.position[1]) and \
                self.in_order(name, t, self.samples["t_gear"], strictly=False):
            self.samples["t_gear"].append(t)      # the same conversion as the truth's times
            self.samples["gear"].append(topics.GEAR_BY_CODE.get(int(msg.position[1]), ""))

    def in_order(self, topic: str, t: float, times: list, strictly: bool = True) -> bool:
        """A sample that goes back in time (another plant on this domain, a replay) is left
        out of the scoring, which needs each series in time order."""
        if not times or t > times[-1] or (not strictly and t == times[-1]):
            return True
        self.out_of_order += 1
        self.health.problem(WARN, f"{topic} went back in time ({self.out_of_order} samples left out of the "
                                  "scoring): two plants on this domain?", out_of_order=self.out_of_order)
        return False

    # ------------------------------------------------------------------ scoring
    def series(self):
        """The scored samples, in time order: times, commanded gear, member speeds, accel, torque."""
        n = len(self.samples["torque"])
        t = np.array(self.samples["t"][:n])
        gear = held_per_sample(t, self.samples["t_gear"], self.samples["gear"])
        velocity = np.array(self.samples["speeds"][:n], dtype=float).reshape(n, len(topics.SPEED_NAMES))
        speeds = {name: velocity[:, i] for i, name in enumerate(topics.SPEED_NAMES)}
        return t, gear, speeds, np.array(self.samples["accel"][:n]), np.array(self.samples["torque"][:n])

    def score_now(self):
        """The timer's scoring: a failure is an ERROR on /diagnostics, never the node's end."""
        try:
            self.score()
        except Exception as exc:        # noqa: BLE001 -- the recording goes on
            self.score_failures += 1
            self.health.problem(ERROR, f"scoring failed: {type(exc).__name__}: {str(exc)[:200]}",
                                score_failures=self.score_failures)

    def score(self, final: bool = False):
        t, gear, speeds, accel, torque = self.series()
        if len(t) < 3:
            return
        for shift in detect_from_speeds(t, gear, speeds, accel, settings=self.detection, kinematics=self.kinematics):
            if shift.t_command in self.scored:
                continue
            settled = shift.complete and t[-1] >= shift.t_end + self.scoring.settle
            if not settled and not final:
                continue
            quality = shift_quality(t, accel, torque, shift, pre_window=self.detection.pre_window,
                                    **self.scoring.keywords())
            self.scored[shift.t_command] = quality
            self.publish_quality(quality)

    def publish_quality(self, quality: dict):
        name = f"shift {quality['from_gear']}-{quality['to_gear']} at {quality['t_command']:.3f} s"
        level = OK if quality.get("complete") else WARN
        status = DiagnosticStatus(level=level, name=name, hardware_id="hm440",
                                  message="complete" if quality.get("complete") else "incomplete",
                                  values=[KeyValue(key=k, value=str(v)) for k, v in quality.items()])
        msg = DiagnosticArray(status=[status])
        # stamped with the end of its analysis window, not whenever the timer scored it:
        # the same in every lockstep run of the scenario
        end = quality.get("window_end")
        end = end if isinstance(end, float) and math.isfinite(end) and end >= 0 else quality["t_command"]
        stamp_ns = topics.stamp_ns_of(end)
        msg.header.stamp = stamp_from_ns(stamp_ns)
        self.pub_quality.publish(msg)
        if self.bag:
            self.bag.write(topics.SHIFT_QUALITY, msg, stamp_ns)
        self.published += 1

    def close(self):
        if self.closed:
            return
        self.closed = True
        failure = None
        try:
            self.score(final=True)
        except Exception as exc:        # noqa: BLE001 -- the bag is closed whatever scoring did
            failure = exc
        self.recorder.close()
        if self.bag:
            with open(os.path.join(self.bag_dir, "shift_quality.json"), "w") as handle:
                json.dump(json_ready(list(self.scored.values())), handle, indent=2, allow_nan=False)
            wall = time.perf_counter() - self.wall_start
            cpu = time.process_time() - self.cpu_start
            stats = {"messages": self.bag.message_count, "wall_s": wall, "cpu_s": cpu,
                     "messages_per_s": self.bag.message_count / wall if wall > 0 else 0.0,
                     "cpu_fraction": cpu / wall if wall > 0 else 0.0}
            with open(os.path.join(self.bag_dir, "recorder_stats.json"), "w") as handle:
                json.dump(stats, handle, indent=2)
        if failure is not None:
            raise RuntimeError(f"scoring the last shifts failed ({type(failure).__name__}: {failure}); "
                               "the bag is closed") from failure


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(MetricsNode, argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
