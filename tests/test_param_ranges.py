"""Every number of a parameter file lies in its leaf's physical range (hm440.yaml's
``range``), checked before anything runs: at load, once per file content, and for an
override (--set, --set-belief, a study's sample) on the leaves it replaces. A value
outside is one line naming the file or the override, the field and the range, exit 2."""
from __future__ import annotations

import json
import math

import pytest
import yaml
from conftest import hm440

from hm440_sim import config
from hm440_sim.config import DEFAULT_PARAMS, ConfigError, load_params, load_yaml

INERTIA = "engine.inertia_engine"
INERTIA_RANGE = "[0.01, 2] kg*m^2"          # hm440.yaml's range of engine.inertia_engine
ABSURD = 1e308                              # the test engineer's inertia: ran, and changed the shift table


def numeric_leaves(node, prefix=""):
    """(dotted name, leaf) for every {value: ...} leaf whose value is a number or a list of them."""
    def numeric(v):
        return (isinstance(v, (int, float)) and not isinstance(v, bool)
                or isinstance(v, list) and bool(v) and all(numeric(x) for x in v))
    for key, child in node.items():
        name = f"{prefix}{key}"
        if isinstance(child, dict) and "value" in child:
            if numeric(child["value"]):
                yield name, child
        elif isinstance(child, dict):
            yield from numeric_leaves(child, name + ".")


def in_bounds(x, bounds) -> bool:
    low, high = bounds
    return (low is None or low <= x) and (high is None or x <= high)


def packaged_copy(tmp_path, edit, name="params.yaml") -> str:
    """The packaged file as YAML 1.1 reads and writes it (as a user's copy would be), edited."""
    raw = yaml.safe_load(open(DEFAULT_PARAMS))
    edit(raw)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def set_inertia(value, drop_range=False, **extra):
    def edit(raw):
        leaf = raw["engine"]["inertia_engine"]
        leaf["value"] = value
        if drop_range:
            del leaf["range"]
        leaf.update(extra)
    return edit


# --------------------------------------------------------------------------- the packaged file

PACKAGED = list(numeric_leaves(load_yaml(DEFAULT_PARAMS)))


def test_the_packaged_file_has_its_hundreds_of_numbers():
    assert len(PACKAGED) > 300          # 331 when the ranges came: the walk finds them all


@pytest.mark.parametrize("name,leaf", PACKAGED, ids=[n for n, _ in PACKAGED])
def test_every_number_of_the_packaged_file_has_a_range_holding_its_value(name, leaf):
    assert "range" in leaf, f"{name} has no range"
    spec, value = leaf["range"], leaf["value"]
    per_column = all(isinstance(c, list) for c in spec)
    columns = spec if per_column else [spec]
    for low, high in columns:
        assert all(b is None or isinstance(b, (int, float)) and math.isfinite(b) for b in (low, high))
        assert low is None or high is None or low < high, (name, spec)
    if per_column:                      # a list of rows, one [low, high] per column
        assert all(len(row) == len(columns) and all(in_bounds(x, b) for x, b in zip(row, columns)) for row in value)
    else:
        assert all(in_bounds(x, spec) for x in (value if isinstance(value, list) else [value])), (name, value, spec)


def test_yaml_1_1_reads_every_range_as_numbers():
    """A user's copy made with a YAML 1.1 reader (PyYAML's safe_load reads 1e-5 as a string)
    keeps its ranges numbers."""
    raw = yaml.safe_load(open(DEFAULT_PARAMS))
    bounds = [b for _, leaf in numeric_leaves(raw) for c in (leaf["range"] if isinstance(leaf["range"][0], list)
                                                           else [leaf["range"]]) for b in c]
    assert all(b is None or isinstance(b, (int, float)) for b in bounds)


def test_a_packaged_number_without_a_range_is_a_defect_the_loader_refuses():
    raw = load_yaml(DEFAULT_PARAMS)
    del raw["engine"]["inertia_engine"]["range"]
    with pytest.raises(ConfigError) as info:
        config.checked_ranges(raw, DEFAULT_PARAMS)
    assert info.value.field == INERTIA and "no range" in info.value.message


def test_the_packaged_studies_draw_inside_the_ranges():
    """Every sample the packaged studies draw lies in its range, but for seed-6.2's normal C
    (Table 6.5: mean 0.033, sd 0.01), whose rare negative draws (6.11) cannot take: those runs
    were invalid before the ranges too, and the study says so before it runs."""
    from hm440.study import load_study, study_names
    tree = load_params()
    outside = []
    for name in study_names():
        study = load_study(name)
        samples = study.samples()
        for j, p in enumerate(study.parameters):
            bounds = tree.range_of(p.name).bounds[0]
            outside += [(name, p.name) for x in samples[:, j] if not in_bounds(x, bounds)]
    assert set(outside) <= {("seed-6.2", "friction.mu_c")}
    assert any("friction.mu_c" in note for note in load_study("seed-6.2").notes)


# --------------------------------------------------------------------------- overrides

def test_an_override_outside_its_range_is_refused_and_one_inside_accepted():
    tree = load_params()
    with pytest.raises(ConfigError) as info:
        tree.with_overrides({INERTIA: ABSURD}, source="--set")
    assert (info.value.path, info.value.field) == ("--set", INERTIA)
    assert INERTIA_RANGE in info.value.message and "1e+308" in info.value.message
    assert tree.with_overrides({INERTIA: 0.2}, source="--set").value(INERTIA) == 0.2
    assert tree.value(INERTIA) == 0.087                 # the file's own tree is untouched


@pytest.mark.parametrize("name,value,field", [
    ("tcu.schedule.up_12", [5.0, 5.0, 4.1, 4.2, 4.4, 99.0], "tcu.schedule.up_12[5]"),    # each element
    ("tcu.open_loop.1-2.c2", [[0.0, 0.0], [0.15, 4.0e7]], "tcu.open_loop.1-2.c2[1][1]"),  # the pressure column
    ("tcu.open_loop.1-2.c2", [[0.0, 0.0], [-0.1, 4.0e5]], "tcu.open_loop.1-2.c2[1][0]"),  # the time column
])
def test_a_list_is_checked_element_by_element(name, value, field):
    with pytest.raises(ConfigError) as info:
        load_params(None, {name: value}, source="--set-belief")
    assert info.value.field == field and "outside its range" in info.value.message
    assert load_params(None, {name: value[:1]}).value(name) == value[:1]       # the rest was in range


def test_a_value_just_past_a_bound_is_printed_in_full():
    with pytest.raises(ConfigError, match=r"^--set: friction\.mu_a: 1\.0000001 is outside its range \[0, 1\]$"):
        load_params(None, {"friction.mu_a": 1.0000001}, source="--set")


def test_check_before_start_refuses_an_absurd_physics_file(tmp_path):
    """What hm440 launch runs before it starts a process, on the file alone."""
    from hm440.stack import StackOptions, check_before_start
    bad = packaged_copy(tmp_path, set_inertia(ABSURD), "BAD.yaml")
    with pytest.raises(ConfigError) as info:
        check_before_start(StackOptions(scenario="shift-12", physics_params=bad))
    assert (info.value.path, info.value.field) == (bad, INERTIA)


def test_the_range_is_checked_once_per_file_content_and_an_override_checks_only_its_leaves(tmp_path, monkeypatch):
    calls = []
    checked = config.checked_ranges
    monkeypatch.setattr(config, "checked_ranges", lambda raw, path: calls.append(path) or checked(raw, path))
    path = packaged_copy(tmp_path, set_inertia(0.1))
    tree = load_params(path)
    assert load_params(path) is tree and calls == [path]            # the second load is the cached tree
    for k in range(50):                                             # a study's runs
        tree.with_overrides({"friction.mu_a": 0.05 + k * 1e-4})
    assert calls == [path]


def test_an_override_of_a_tree_built_in_code_takes_the_packaged_ranges():
    tree = config.ParamTree("code", load_yaml(DEFAULT_PARAMS))      # no ranges of its own
    with pytest.raises(ConfigError, match=r"engine\.inertia_engine: 1e\+308 kg\*m\^2 is outside"):
        tree.with_overrides({INERTIA: ABSURD})


# --------------------------------------------------------------------------- a user's file

def test_a_user_file_without_a_range_takes_the_packaged_one(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_params(packaged_copy(tmp_path, set_inertia(5.0, drop_range=True)))
    assert info.value.field == INERTIA and INERTIA_RANGE in info.value.message
    assert f"(the range of {DEFAULT_PARAMS})" in info.value.message
    tree = load_params(packaged_copy(tmp_path, set_inertia(1.0, drop_range=True), "ok.yaml"))
    assert tree.range_of(INERTIA) == load_params().range_of(INERTIA)
    with pytest.raises(ConfigError, match="outside its range"):
        tree.with_overrides({INERTIA: 5.0}, source="--set")


def test_a_user_range_of_its_own_is_the_one_checked(tmp_path):
    """A heavier engine than any car's: the file says so with a range of its own."""
    tree = load_params(packaged_copy(tmp_path, set_inertia(5.0, range=[0.01, 10.0])))
    assert tree.value(INERTIA) == 5.0 and tree.range_of(INERTIA).bounds == ((0.01, 10.0),)


def test_a_user_leaf_in_another_unit_must_give_its_range(tmp_path):
    path = packaged_copy(tmp_path, set_inertia(870.0, drop_range=True, unit="kg*cm^2"))
    with pytest.raises(ConfigError, match="another unit than kg\\*cm\\^2: give it range"):
        load_params(path)


def test_a_user_number_the_packaged_file_lacks_needs_a_range(tmp_path):
    def edit(raw):
        raw["tcu"]["ramp"] = {"time": {"value": 0.4, "unit": "s", "source": "assumed"}}
    with pytest.raises(ConfigError) as info:
        load_params(packaged_copy(tmp_path, edit))
    assert info.value.field == "tcu.ramp.time" and "give it range" in info.value.message


@pytest.mark.parametrize("spec,message", [
    ("wide", r"expected \[low, high\]"),
    ([1.0], r"expected \[low, high\]"),
    ([2.0, 1.0], "low must be below high"),
    ([0.01, math.inf], "must be finite"),                # null is the unbounded end
    ([[0.0, 1.0], [0.0, 2.0]], "a unit per column"),     # columns on a one-column unit
    ([True, 2.0], r"expected \[low, high\]"),
])
def test_a_malformed_range_is_one_line_naming_it(tmp_path, spec, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_params(packaged_copy(tmp_path, set_inertia(0.1, range=spec)))
    assert info.value.field == f"{INERTIA}.range" and "\n" not in str(info.value)


def test_a_null_bound_is_unbounded(tmp_path):
    tree = load_params(packaged_copy(tmp_path, set_inertia(1.0e6, range=[0.01, None])))
    assert tree.value(INERTIA) == 1.0e6
    with pytest.raises(ConfigError, match=r"outside its range \[0.01, inf\] kg\*m\^2"):
        tree.with_overrides({INERTIA: 0.001})


# --------------------------------------------------------------------------- the command line

def one_line_exit_2(done, *names):
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    for name in names:
        assert name in done.stderr, (name, done.stderr)


@pytest.mark.parametrize("how", ["--params", "--set", "--set-belief"])
def test_an_absurd_inertia_under_sim_is_one_line_and_exit_2(tmp_path, how):
    if how == "--params":
        bad = packaged_copy(tmp_path, set_inertia(ABSURD), "BAD.yaml")
        args, source = ["--params", bad], bad
    else:
        args, source = [how, f"{INERTIA}={ABSURD}"], how
    done = hm440("sim", "shift-12", "--plant-only", "--no-plots", "--out", str(tmp_path / "out"), *args)
    one_line_exit_2(done, source, INERTIA, INERTIA_RANGE)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("how", ["--physics", "--set"])
def test_an_absurd_inertia_under_launch_fails_before_any_node_starts(tmp_path, ros_domain, how):
    if how == "--physics":
        bad = packaged_copy(tmp_path, set_inertia(ABSURD), "BAD.yaml")
        args, source = ["--physics", bad], bad
    else:
        args, source = ["--set", f"{INERTIA}={ABSURD}"], "--set"
    bag, out = tmp_path / "bag", tmp_path / "out"
    done = hm440("launch", "shift-12", "--bag", str(bag), "--out", str(out), "--no-plots", *args, timeout=120)
    one_line_exit_2(done, source, INERTIA, INERTIA_RANGE)
    assert not bag.exists() and not out.exists()         # check_before_start refused it: no node ran


def test_a_study_sample_outside_its_range_is_an_invalid_run_naming_the_range(tmp_path):
    from hm440.study.runner import RunTask, evaluate
    row = evaluate(RunTask(0, 0, "shift-12", "pid", ((INERTIA, 3.0),), (), None, 1, None))
    assert row["status"] == "invalid" and INERTIA in row["reason"] and INERTIA_RANGE in row["reason"]
    belief = evaluate(RunTask(1, 0, "shift-12", "pid", (), ((INERTIA, 3.0),), None, 1, None))
    assert belief["status"] == "invalid" and belief["reason"].startswith("study (belief): ")


def study_file(tmp_path, parameters) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(json.dumps({"name": "s", "scenarios": "shift-12", "controllers": "pid", "runs": 10,
                                "seed": 1, "parameters": parameters}))
    return str(path)


def test_a_study_that_can_draw_outside_a_range_says_so_and_one_that_only_can_is_refused(tmp_path):
    from hm440.study import load_study
    around_zero = load_study(study_file(tmp_path, {"friction.mu_c": {"distribution": "normal", "mean": 0.0,
                                                                     "sd": 0.03}}))
    (note,) = around_zero.notes
    assert "parameters.friction.mu_c" in note and "[0, 10] s/rad" in note and "probability 0.5 " in note
    inside = load_study(study_file(tmp_path, {"friction.mu_c": {"distribution": "truncated_normal", "mean": 0.033,
                                                                "sd": 0.01, "low": 0.0},
                                              "driveline.mass_vehicle": {"distribution": "uniform", "low": 0.8,
                                                                         "high": 1.2, "relative": True}}))
    assert inside.notes == ()
    path = study_file(tmp_path, {"driveline.mass_vehicle": {"distribution": "lognormal", "median": 2.0e5,
                                                            "sigma_log": 0.1}})
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert info.value.field == "parameters.driveline.mass_vehicle" and "[500, 5000] kg" in info.value.message
    one_line_exit_2(hm440("study", path, "--out", str(tmp_path / "o"), "--quiet"), path, "driveline.mass_vehicle")
