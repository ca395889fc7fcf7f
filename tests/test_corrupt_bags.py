"""Damaged bags (issue 13, item 7): every read checks the chunk CRCs; damage is a clear
error or a damaged chunk named in ``bag info``, never a traceback and never changed
numbers passed off as the recording."""
from __future__ import annotations

import os
import random
import shutil

import pytest
from conftest import cli, hm440

from hm440_metrics.bag import BagError, bag_file_name, read_bag, scan_bag
from hm440_metrics.bagtools import bag_info

REFERENCE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bags", "shift-12-pid")
FLIPS = 30


@pytest.fixture(scope="module")
def original():
    from hm440.report import report
    return read_bag(REFERENCE), report([REFERENCE], as_json=True)


def damaged_copy(tmp_path, mutate) -> str:
    bag = tmp_path / "shift-12-pid"
    shutil.copytree(REFERENCE, bag)
    f = bag / bag_file_name(bag)
    data = bytearray(f.read_bytes())
    mutate(data)
    f.write_bytes(bytes(data))
    return str(bag)


@pytest.mark.parametrize("seed", range(FLIPS))
def test_a_flipped_bit_is_never_silent(tmp_path, original, seed):
    from hm440.report import report
    messages, scores = original
    rng = random.Random(seed)

    def flip(data):
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    bag = damaged_copy(tmp_path, flip)
    try:
        assert read_bag(bag) == messages                  # unharmed where it reads at all
    except BagError:
        pass
    try:
        info = bag_info(bag)
        assert info["intact"] == (scan_bag(bag).messages == messages)   # damage is reported, not skipped
    except BagError:
        pass
    try:
        assert report([bag], as_json=True) == scores
    except BagError:
        pass


def chunk_middle(data) -> int:
    """A byte in the middle of the bag's third chunk."""
    from hm440_metrics.bag.format import _OP_CHUNK
    from hm440_metrics.bag.recovery import _records
    chunks = [(start, end) for op, start, end in _records(memoryview(bytes(data))) if op == _OP_CHUNK]
    start, end = chunks[2]
    return (start + end) // 2


def test_a_damaged_chunk_is_named_by_info_and_dropped_by_reindex(tmp_path, original):
    def hit_a_chunk(data):
        data[chunk_middle(data)] ^= 0x10
    bag = damaged_copy(tmp_path, hit_a_chunk)
    info = bag_info(bag)
    assert info["complete"] and not info["intact"] and len(info["corrupt_chunks"]) == 1
    assert info["message_count"] < len(original[0])
    shown = hm440("bag", "info", bag)
    assert shown.returncode == 0 and "DAMAGED:           1 of" in shown.stdout
    fixed = hm440("bag", "reindex", bag)
    assert fixed.returncode == 0 and "1 damaged chunks dropped" in fixed.stdout
    assert bag_info(bag)["intact"]


@pytest.mark.parametrize("command", [["report", "BAG"], ["bag", "play", "BAG", "--rate", "100"], ["bag", "info", "BAG"],
                                     ["bag", "resim", "BAG", "--scenario", "shift-12"]])
@pytest.mark.parametrize("damage", ["metadata", "zstd", "truncated"])
def test_the_command_line_says_one_line_on_a_damaged_bag(tmp_path, command, damage, ros_domain):
    if damage == "metadata":
        bag = damaged_copy(tmp_path, lambda data: None)
        with open(os.path.join(bag, "metadata.yaml"), "w") as handle:
            handle.write("rosbag2_bagfile_information: [\x00: {{{\n")
    elif damage == "zstd":
        def garble(data):
            middle = chunk_middle(data)
            data[middle:middle + 64] = b"\xaa" * 64
        bag = damaged_copy(tmp_path, garble)
    else:
        bag = damaged_copy(tmp_path, lambda data: data.__delitem__(slice(len(data) // 2, None)))
    argv = [bag if arg == "BAG" else arg for arg in command]
    # the commands that start no node run in this process but for one damage each
    done = hm440(*argv, timeout=120) if damage == "metadata" or command[:2] in (["bag", "play"], ["bag", "resim"]) \
        else cli(*argv)
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    assert done.returncode in (0, 2), done.stderr
    if done.returncode == 2:
        assert done.stderr.count("\n") == 1, done.stderr
