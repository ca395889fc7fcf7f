"""The reference bags under bags/: decode, re-simulate exactly, re-score to the live numbers."""
import json
import os

import pytest

from hm440_sim import topics

ROOT = os.path.join(os.path.dirname(__file__), "..", "bags")
BAGS = {"shift-12-pid": ("shift-12", 1000.0, 2501), "drive-wot-250hz": ("drive-wot", 250.0, 5001)}


pytestmark = pytest.mark.usefixtures("ros_domain")


@pytest.mark.parametrize("name", BAGS)
def test_reference_bag_decodes_and_matches_its_metadata(name):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from hm440_metrics.bag import bag_file_name, read_metadata
    bag = os.path.join(ROOT, name)
    counts = {}
    with open(os.path.join(bag, bag_file_name(bag)), "rb") as handle:
        for _, channel, _, _ in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts[topics.SPEEDS] == BAGS[name][2]
    assert read_metadata(bag)["message_count"] == sum(counts.values())


@pytest.mark.parametrize("name", BAGS)
def test_reference_bag_resimulates_exactly(name):
    from hm440.replay import resimulate
    scenario, rate, n = BAGS[name]
    replay = resimulate(os.path.join(ROOT, name), scenario, rate_hz=rate)
    assert len(replay.t) == n
    assert replay.max_abs_error == 0.0


def test_replaying_a_shift_into_the_metrics_node_gives_the_live_scores(tmp_path):
    """Play the recorded speeds, truth and gear into a fresh metrics node: same numbers.
    Scoring uses the messages' own stamps, so the replay's timing does not enter."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from hm440_metrics.ros.node import MetricsNode
    from hm440_metrics.ros.recorder import BagPlayer
    bag = os.path.join(ROOT, "shift-12-pid")
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        metrics = MetricsNode(context=context, parameter_overrides=[Parameter("bag_dir", value=str(tmp_path / "r"))])
        player = BagPlayer(bag, rate=5.0, topics=[topics.SPEEDS, topics.TRUTH, topics.GEAR], context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(metrics)
        executor.add_node(player)

        def pump():
            executor.spin_once(timeout_sec=0.0)
        player.wait_for_subscribers(20.0, pump)
        player.play(pump)
        for _ in range(2000):
            pump()
        metrics.close()
    finally:
        rclpy.shutdown(context=context)
    live = json.load(open(os.path.join(bag, "shift_quality.json")))
    replayed = json.load(open(tmp_path / "r" / "shift_quality.json"))
    assert len(replayed) == len(live) == 1
    for key, value in live[0].items():
        if isinstance(value, float):
            assert replayed[0][key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        else:
            assert replayed[0][key] == value, key
