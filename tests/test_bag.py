"""hm440_metrics.bag: rosbag2-compatible MCAP bags, checked with independent readers
(mcap's own readers and mcap_ros2's CDR decoder built from the stored schema text)."""
from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from hm440_metrics import bag as bagmod
from hm440_metrics.bag import BagError, BagWriter, read_bag, read_metadata, recover_bag, scan_bag

pytest.importorskip("mcap_ros2.decoder")
from mcap.exceptions import McapError  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

SEP = "=" * 80
TOPIC_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/hm440/speeds": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/hm440/note": "std_msgs/msg/String",
}
SPEED_NAMES = ["engine", "turbine", "wheel"]
N_STEPS = 50
DT_NS = 2_000_000  # 2 ms simulated
T0_NS = 1_000_000_000


def _stamp(t_ns):
    from builtin_interfaces.msg import Time
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _messages():
    """(topic, message, t_ns) in time order, one of each kind per step, plus the
    expected decoded values."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    out = []
    for i in range(N_STEPS):
        t = T0_NS + i * DT_NS
        out.append(("/clock", Clock(clock=_stamp(t)), t))
        js = JointState(name=SPEED_NAMES, velocity=[100.0 + i, 50.5 * i, -0.25 * i])
        js.header.stamp = _stamp(t)
        js.header.frame_id = "hm440"
        out.append(("/hm440/speeds", js, t))
        if i % 10 == 0:
            arr = DiagnosticArray()
            arr.header.stamp = _stamp(t)
            arr.status = [
                DiagnosticStatus(level=DiagnosticStatus.OK, name="plant", message="ok", hardware_id="sim",
                                 values=[KeyValue(key="step", value=str(i)), KeyValue(key="dt", value="0.002")]),
                DiagnosticStatus(level=DiagnosticStatus.WARN, name="tcu", message=f"shift {i}", values=[]),
            ]
            out.append(("/diagnostics", arr, t))
            out.append(("/hm440/note", String(data=f"step {i} \u00b0C"), t))
    return out


def _write_bag(path, chunk_size=bagmod.DEFAULT_CHUNK_SIZE):
    msgs = _messages()
    from rclpy.serialization import serialize_message
    w = BagWriter(path, chunk_size=chunk_size, serialize=serialize_message)
    for topic, type_name in TOPIC_TYPES.items():
        w.add_topic(topic, type_name)
    for topic, msg, t in msgs:
        w.write(topic, msg, t)
    return w, msgs


@pytest.fixture(scope="module")
def written_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run1"
    w, msgs = _write_bag(path)
    w.close()
    return path, w, msgs


def _decoded(path):
    mcap_file = path / f"{path.name}_0.mcap"
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(s.name, c.topic, m.log_time, m.publish_time, d)
                for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]


def test_layout_and_header(written_bag):
    path, _, _ = written_bag
    assert sorted(os.listdir(path)) == ["metadata.yaml", "run1_0.mcap"]
    with open(path / "run1_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == "ros2"
        assert "hm440" in header.library
        summary = reader.get_summary()
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {s.name for s in summary.schemas.values()} == set(TOPIC_TYPES.values())
    by_topic = {c.topic: c for c in summary.channels.values()}
    assert set(by_topic) == set(TOPIC_TYPES)
    for topic, ch in by_topic.items():
        assert ch.message_encoding == "cdr"
        assert summary.schemas[ch.schema_id].name == TOPIC_TYPES[topic]
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")


def test_independent_decoder_reads_every_field(written_bag):
    path, _, msgs = written_bag
    decoded = _decoded(path)
    assert len(decoded) == len(msgs)
    for (topic, msg, t), (type_name, dtopic, log_time, publish_time, d) in zip(msgs, decoded):
        assert dtopic == topic and type_name == TOPIC_TYPES[topic]
        assert log_time == publish_time == t
        if topic == "/clock":
            assert (d.clock.sec, d.clock.nanosec) == (t // 10**9, t % 10**9)
        elif topic == "/hm440/speeds":
            assert list(d.name) == SPEED_NAMES
            assert list(d.velocity) == list(msg.velocity)
            assert list(d.position) == [] and list(d.effort) == []
            assert d.header.frame_id == "hm440"
            assert d.header.stamp.sec * 10**9 + d.header.stamp.nanosec == t
        elif topic == "/diagnostics":
            assert [s.name for s in d.status] == ["plant", "tcu"]
            assert [s.level for s in d.status] == [0, 1]
            assert d.status[0].hardware_id == "sim"
            assert [(kv.key, kv.value) for kv in d.status[0].values] == [
                (kv.key, kv.value) for kv in msg.status[0].values]
            assert d.status[1].message == msg.status[1].message and list(d.status[1].values) == []
        else:
            assert d.data == msg.data


def test_metadata_yaml_matches_contents(written_bag):
    path, w, msgs = written_bag
    raw = yaml.safe_load((path / "metadata.yaml").read_text())
    info = raw["rosbag2_bagfile_information"]
    assert info == read_metadata(path)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == "" and info["custom_data"] == {}
    expected_counts = {}
    for topic, _, _ in msgs:
        expected_counts[topic] = expected_counts.get(topic, 0) + 1
    decoded_counts = {}
    for _, topic, _, _, _ in _decoded(path):
        decoded_counts[topic] = decoded_counts.get(topic, 0) + 1
    assert decoded_counts == expected_counts == w.counts
    assert info["message_count"] == len(msgs)
    got = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in got.items()} == expected_counts
    for topic, t in got.items():
        md = t["topic_metadata"]
        assert md["type"] == TOPIC_TYPES[topic] and md["serialization_format"] == "cdr"
        assert isinstance(md["offered_qos_profiles"], list) and md["offered_qos_profiles"][0]["depth"] == 0
        assert md["type_description_hash"] == bagmod.type_hash(TOPIC_TYPES[topic])
    t_first, t_last = msgs[0][2], msgs[-1][2]
    assert info["starting_time"] == {"nanoseconds_since_epoch": t_first}
    assert info["duration"] == {"nanoseconds": t_last - t_first}
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["files"] == [{"path": "run1_0.mcap", "starting_time": {"nanoseconds_since_epoch": t_first},
                              "duration": {"nanoseconds": t_last - t_first}, "message_count": len(msgs)}]
    # the in-file rosbag2 metadata record says the same
    with open(path / "run1_0.mcap", "rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name == "rosbag2"]
    assert yaml.safe_load(records[-1].metadata["serialized_metadata"]) == info


def test_own_reader_round_trip(written_bag):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    path, _, msgs = written_bag
    got = read_bag(path)
    assert [(m.topic, m.t_ns) for m in got] == [(tp, t) for tp, _, t in msgs]
    speeds = [m for m in got if m.topic == "/hm440/speeds"]
    assert speeds[3].type_name == "sensor_msgs/msg/JointState"
    assert list(deserialize_message(speeds[3].data, JointState).velocity) == [103.0, 151.5, -0.75]
    assert [m.topic for m in read_bag(path, topics=["/clock"])] == ["/clock"] * N_STEPS


def test_schema_text_full_dependencies():
    js = bagmod.schema_text("sensor_msgs/msg/JointState")
    share = Path(sys.prefix) / "share"
    assert js.startswith((share / "sensor_msgs/msg/JointState.msg").read_text())
    assert f"\n{SEP}\nMSG: std_msgs/Header\n" in js
    assert f"\n{SEP}\nMSG: builtin_interfaces/Time\n" in js
    assert js.index("MSG: std_msgs/Header") < js.index("MSG: builtin_interfaces/Time")
    diag = bagmod.schema_text("diagnostic_msgs/DiagnosticArray")
    msg_lines = [line for line in diag.splitlines() if line.startswith("MSG: ")]
    assert msg_lines == ["MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
                         "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert diag.count(SEP) == 4
    assert bagmod.schema_text("std_msgs/msg/String") == (share / "std_msgs/msg/String.msg").read_text()


def test_msg_dependency_parsing():
    text = textwrap.dedent("""\
        # comment Foo bar
        int8 FOO=1
        string BAR="x # y"
        Header header   # unqualified: same package
        geometry_msgs/Point[] points
        Other[3] fixed
        Third[<=2] bounded
        string<=16 short_name
        wstring wide
        float64[<=3] dims
        pkg2/msg/Full full
        uint8 level 3
        """)
    assert bagmod.msg_dependencies(text, "mypkg") == [
        "geometry_msgs/Point", "mypkg/Header", "mypkg/Other", "mypkg/Third", "pkg2/Full"]


def test_refuses_non_empty_folder_and_double_close(tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x.txt").write_text("keep me")
    with pytest.raises(BagError, match="busy"):
        BagWriter(tmp_path / "busy")
    assert (tmp_path / "busy" / "x.txt").read_text() == "keep me"
    (tmp_path / "afile").write_text("")
    with pytest.raises(ValueError, match="afile"):
        BagWriter(tmp_path / "afile")
    (tmp_path / "empty").mkdir()
    w = BagWriter(tmp_path / "empty")
    # initial metadata.yaml is there at open
    assert read_metadata(tmp_path / "empty")["message_count"] == 0
    w.add_topic("/hm440/note", "std_msgs/String")
    w.write("/hm440/note", b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 5)  # pre-serialized std_msgs/String "a"
    w.close()
    w.close()
    with pytest.raises(BagError):
        w.write("/hm440/note", b"", 6)
    assert read_metadata(tmp_path / "empty")["message_count"] == 1
    assert [m.data for m in read_bag(tmp_path / "empty")] == [b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00"]


def test_type_checks(tmp_path):
    from std_msgs.msg import String
    from sensor_msgs.msg import JointState

    from rclpy.serialization import serialize_message
    with BagWriter(tmp_path / "b", serialize=serialize_message) as w:
        w.write("/auto", String(data="x"), 1)  # registers /auto as std_msgs/msg/String
        assert w.topics == {"/auto": "std_msgs/msg/String"}
        with pytest.raises(BagError, match="JointState"):
            w.write("/auto", JointState(), 2)
        with pytest.raises(BagError):
            w.add_topic("/auto", "sensor_msgs/msg/JointState")
        with pytest.raises(BagError):
            w.write("/unregistered", b"abc", 3)
        with pytest.raises(BagError):
            w.write("/auto", String(), -1)
        with pytest.raises(BagError):
            w.add_topic("/x", "not a type")
    assert w.counts == {"/auto": 1}


def test_import_needs_no_ros():
    code = ("import sys; import hm440_metrics.bag as b; "
            "assert 'rclpy' not in sys.modules, 'rclpy imported'; "
            "print(b.schema_text('rosgraph_msgs/msg/Clock').count('MSG:'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=str(Path(__file__).resolve().parents[1]))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


KILLED_WRITER = """
import os, sys
sys.path.insert(0, {root!r})
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from hm440_metrics.bag import BagWriter
w = BagWriter({path!r}, chunk_size={chunk}, serialize=serialize_message)
w.add_topic("/hm440/note", "std_msgs/msg/String")
for i in range({n}):
    w.write("/hm440/note", String(data="message %05d " % i + "x" * 40), 1000 + i)
print(w.chunks_written, flush=True)
os._exit(0)  # killed: no close(), no summary, no footer
"""


def test_killed_writer_loses_only_the_open_chunk(tmp_path):
    n, chunk = 400, 4096
    path = tmp_path / "killed"
    root = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", KILLED_WRITER.format(root=root, path=str(path), chunk=chunk, n=n)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    chunks_written = int(out.stdout.strip())
    assert chunks_written >= 5
    data = (path / "killed_0.mcap").read_bytes()
    assert not data.endswith(b"\x89MCAP0\r\n")  # no footer magic: the file was never finished

    # An independent reading with mcap's own sequential StreamReader: every message of the
    # complete chunks comes back; the stream then ends inside the unfinished data.
    got = []
    with pytest.raises((McapError, struct.error)):
        for rec in StreamReader(io.BytesIO(data)).records:
            if type(rec).__name__ == "Message":
                got.append(rec)
    assert got, "no message recovered"
    times = [m.log_time for m in got]
    assert times == list(range(1000, 1000 + len(got)))  # a gap-free prefix
    lost = n - len(got)
    per_chunk = n / (chunks_written + 1)
    assert 0 <= lost <= 2 * per_chunk, f"lost {lost} of {n} ({chunks_written} chunks of ~{per_chunk:.0f})"
    print(f"killed writer: {len(got)} of {n} messages recovered, {lost} lost (open chunk)")

    # metadata.yaml was rewritten at each chunk: it describes exactly what is on disk
    info = read_metadata(path)
    assert info["message_count"] == len(got)
    assert info["topics_with_message_count"][0]["message_count"] == len(got)

    # our tolerant scan agrees, and the complete read refuses the file clearly
    scan = scan_bag(path)
    assert not scan.complete and scan.chunks == chunks_written
    assert [m.t_ns for m in scan.messages] == times
    assert scan.counts == {"/hm440/note": len(got)}
    with pytest.raises(BagError, match="hm440 bag reindex"):
        read_bag(path)

    # recover_bag writes a complete bag that the independent decoder reads in full
    scan2 = recover_bag(path, tmp_path / "recovered")
    assert len(scan2.messages) == len(got)
    rec = tmp_path / "recovered"
    decoded = _decoded(rec)
    assert [d.data for *_, d in decoded] == ["message %05d " % i + "x" * 40 for i in range(len(got))]
    assert read_metadata(rec)["message_count"] == len(got)
    with open(rec / "recovered_0.mcap", "rb") as f:
        ch = list(make_reader(f).get_summary().channels.values())[0]
    assert ch.metadata["offered_qos_profiles"] == bagmod.DEFAULT_QOS_YAML


def test_closed_bag_scans_complete(written_bag):
    path, _, msgs = written_bag
    scan = scan_bag(path)
    assert scan.complete and scan.truncated_bytes == 0
    assert len(scan.messages) == len(msgs)


def test_small_chunks_and_flush(tmp_path):
    w, msgs = _write_bag(tmp_path / "small", chunk_size=1024)
    assert w.chunks_written > 3
    w.flush()
    n_before = w.chunks_written
    w.flush()  # nothing pending: no empty chunk
    assert w.chunks_written == n_before
    w.close()
    assert len(_decoded(tmp_path / "small")) == len(msgs)
    with open(tmp_path / "small" / "small_0.mcap", "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) == w.chunks_written
