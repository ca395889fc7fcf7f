"""The worked example of docs/architecture.md is real: its module, registered as the
document says, runs a shift in the closed loop."""
from __future__ import annotations

import os
import re
import types

import numpy as np
import yaml

from hm440_sim.config import DEFAULT_PARAMS, load_params

DOC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "architecture.md")


def example_module():
    code = re.findall(r"```python\n(.*?)```", open(DOC, encoding="utf-8").read(), re.S)
    assert len(code) == 1
    module = types.ModuleType("hm440_tcu.controllers.ramp")
    module.__package__ = "hm440_tcu.controllers"
    exec(compile(code[0], DOC, "exec"), module.__dict__)
    return module


def test_the_documented_controller_runs_a_shift(tmp_path, monkeypatch):
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario
    from hm440_tcu import controllers
    ramp = example_module()
    monkeypatch.setitem(controllers.REGISTRY, "ramp", controllers.shift_by_shift(ramp.RampFamily))
    raw = yaml.safe_load(open(DEFAULT_PARAMS))
    raw["tcu"]["ramp"] = {"time": {"value": 0.4, "unit": "s", "range": [0.05, 2.0], "source": "assumed: the example's"}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))
    r = run_closed_loop(load_scenario("shift-12"), load_params(str(path)), controller="ramp")
    (shift,) = r.shifts
    assert (shift.from_gear, shift.to_gear) == ("1", "2") and np.isfinite(shift.t_lockup)
    assert r.tcu.gear == "2"
    c2 = r.commands[:, 1][(r.control_t > shift.t_command) & (r.control_t < shift.t_command + 0.2)]
    assert np.all(np.diff(c2) >= 0.0) and c2[-1] > c2[0]          # the ramp, rising
