"""The worked example of docs/architecture.md is real: its module, registered as the
document says, runs a shift in the closed loop."""
from __future__ import annotations

import importlib
import os
import re

import numpy as np
import yaml

from hm440_sim.config import DEFAULT_PARAMS, load_params

DOC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "architecture.md")


def example_module(folder, monkeypatch):
    """The document's module, written to a file of its own in ``folder`` and imported (a
    file, as a module of yours would be: numba compiles and caches from its source)."""
    code = re.findall(r"```python\n(.*?)```", open(DOC, encoding="utf-8").read(), re.S)
    assert len(code) == 1
    name = f"ramp_example_{os.getpid()}"
    (folder / f"{name}.py").write_text(code[0])
    monkeypatch.syspath_prepend(str(folder))
    return importlib.import_module(name)


def test_the_documented_controller_runs_a_shift_compiled_and_in_python_alike(tmp_path, monkeypatch):
    """One module and one registry line: the compiled loop runs it with no other file
    changed (hm440/fast_loop.py names no controller), and the Python loop, which calls
    the same kernels one step at a time, gives the same run to the bit."""
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario
    from hm440_tcu import controllers
    ramp = example_module(tmp_path, monkeypatch)
    monkeypatch.setitem(controllers.REGISTRY, "ramp", controllers.shift_by_shift(ramp.RampFamily))
    raw = yaml.safe_load(open(DEFAULT_PARAMS))
    raw["tcu"]["ramp"] = {"time": {"value": 0.4, "unit": "s", "range": [0.05, 2.0], "source": "assumed: the example's"}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))
    runs = {fused: run_closed_loop(load_scenario("shift-12"), load_params(str(path)), controller="ramp", fused=fused)
            for fused in (True, False)}
    r = runs[True]
    assert r.stats["fused_loop"] and not runs[False].stats["fused_loop"]
    (shift,) = r.shifts
    assert (shift.from_gear, shift.to_gear) == ("1", "2") and np.isfinite(shift.t_lockup)
    assert r.tcu.gear == "2"
    c2 = r.commands[:, 1][(r.control_t > shift.t_command) & (r.control_t < shift.t_command + 0.2)]
    assert np.all(np.diff(c2) >= 0.0) and c2[-1] > c2[0]          # the ramp, rising
    np.testing.assert_array_equal(r.data, runs[False].data)
    np.testing.assert_array_equal(r.commands, runs[False].commands)
    assert r.shifts == runs[False].shifts and r.events == runs[False].events


def test_the_compiled_loop_names_no_controller_or_estimator():
    """hm440/fast_loop.py is built from the laws' kernels: no controller family or
    estimator is named in its code (its docstring and comments aside)."""
    import ast

    import hm440.fast_loop as fast_loop
    tree = ast.parse(open(fast_loop.__file__).read())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | \
        {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | \
        {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    words = {w for n in names for w in n.lower().split("_")}
    named = words & {"pid", "open", "smc", "kalman", "thau"}
    assert not named, named
