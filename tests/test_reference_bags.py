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


# rad/s: a bag recorded on another arithmetic platform (hm440_sim.jit.arithmetic_platform)
# re-simulates to within libm's last bit amplified by the run: 1.6e-13 seen for shift-12
# recorded on one x86_64 machine and re-simulated on an AMD EPYC one. A change to the
# physics, the TCU or a parameter moves the speeds by far more than this (1e-6 rad/s and up).
OTHER_PLATFORM_SPEED_TOLERANCE = 1e-9


@pytest.mark.parametrize("name", BAGS)
def test_reference_bag_resimulates_exactly(name):
    """To the bit on the platform the bag was recorded on; elsewhere to within
    OTHER_PLATFORM_SPEED_TOLERANCE (the same-machine exactness of a freshly recorded bag is
    test_ros_stack's test_resimulating_a_lockstep_bag_reproduces_it_exactly)."""
    from hm440.replay import resimulate
    from hm440_metrics.bag import PLATFORM_KEY, read_metadata
    from hm440_sim.jit import arithmetic_platform
    scenario, rate, n = BAGS[name]
    bag = os.path.join(ROOT, name)
    replay = resimulate(bag, scenario, rate_hz=rate)
    assert len(replay.t) == n
    recorded_on = (read_metadata(bag).get("custom_data") or {}).get(PLATFORM_KEY)
    if recorded_on == arithmetic_platform():
        assert replay.max_abs_error == 0.0
    else:
        assert replay.max_abs_error <= OTHER_PLATFORM_SPEED_TOLERANCE, f"recorded on {recorded_on!r}"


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
