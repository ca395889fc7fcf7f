"""Bad files give one line naming the file and the field, never a traceback or a hang
(issue 13, item 8: scenario and parameter files)."""
from __future__ import annotations

import contextlib
import tracemalloc

import pytest
import yaml
from conftest import hm440

from hm440_sim.config import MAX_YAML_BYTES, ConfigError, load_params, load_yaml
from hm440_sim.scenario import load_scenario, resolve

ALIAS_BOMB = "\n".join(["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
                       + [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
                       + ["name: *a8"]) + "\n"
# what parsing a hostile file may allocate at its peak: memory, not wall time, is what a
# bomb expands (a real parameter file of ~40 kB peaks at a few MB)
PARSE_MEMORY_BYTES = 64 * 1024 * 1024


@contextlib.contextmanager
def allocated():
    """``peak()``: the most memory Python held at once inside the block (tracemalloc)."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    peaks = []
    try:
        yield lambda: peaks[0]
    finally:
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()


def scenario_with(tmp_path, **changes):
    raw = yaml.safe_load(open(resolve("shift-12")))
    raw.update(changes)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


@pytest.mark.parametrize("text,message", [
    ("a: " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper"),
    (ALIAS_BOMB, "aliases"),
    ("name: x\nduration: 2.0\nduration: 3.0\n", "duplicate key 'duration' \\(first on line 2\\)"),
])
def test_hostile_yaml_is_refused_quickly(tmp_path, text, message):
    path = tmp_path / "f.yaml"
    path.write_text(text)
    with allocated() as peak, pytest.raises(ConfigError, match=message):
        load_yaml(str(path))
    assert peak() < PARSE_MEMORY_BYTES              # the bomb took 63 s and 5.9 GB before


@pytest.mark.parametrize("shifts,field,message", [
    ([{"t": 1.0, "from": "1", "to": "1"}], r"shifts\[0\]\.to", "changes nothing"),
    ([{"t": 1.0, "from": "1", "to": "3"}], r"shifts\[0\]\.to", "skips gears"),
    ([{"t": 1.0, "from": "3", "to": "4"}], r"shifts\[0\]\.from", "the car is in 1 then"),
    ([{"t": 1.0, "from": "1", "to": "2"}, {"t": 2.0, "from": "3", "to": "4"}], r"shifts\[1\]\.from",
     r"in 2 then \(after shifts\[0\]\)"),
])
def test_impossible_shift_sequences_name_the_field(tmp_path, shifts, field, message):
    with pytest.raises(ConfigError, match=f"{field}: .*{message}"):
        load_scenario(scenario_with(tmp_path, shifts=shifts))


def test_a_bad_scenario_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    path = scenario_with(tmp_path, shifts=[{"t": 1.0, "from": "4", "to": "1"}])
    done = hm440("sim", path, "--plant-only", "--no-plots", "--out", str(tmp_path / "o"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "shifts[0].to" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_hostile_parameter_file_is_refused(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(open(load_params().path).read() + "\nsolver: {}\n")       # a second 'solver:'
    with pytest.raises(ConfigError, match="duplicate key 'solver'"):
        load_params(str(path))


def test_an_endless_device_is_refused_without_reading_it_all():
    """/dev/zero has no size to check first: the read stops past the limit."""
    with allocated() as peak, pytest.raises(ConfigError, match="larger than"):
        load_yaml("/dev/zero")
    assert peak() < 2 * MAX_YAML_BYTES                # one read of the limit and a byte, no more
