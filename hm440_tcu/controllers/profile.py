"""``profile``: the scenario's own actuator profiles, replayed (the seed's open-loop
experiments of chapter 5); the gear follows the scenario's ``shifts``."""
from __future__ import annotations

from hm440_sim.scenario import Scenario

from ..sequencer import IDLE
from ..interface import Measurements, ShiftingController


class ProfileReplay(ShiftingController):
    """Commands = the scenario's actuator profiles at the state's time, by the plant's
    own interpolation (Scenario.commands_at)."""

    def __init__(self, scenario: Scenario):
        super().__init__()
        self.scenario = scenario
        self.gear = scenario.initial.gear
        if self.gear == "N" and scenario.shifts:
            self.gear = scenario.shifts[0].from_gear     # the seed's "immediate engagement of 1st"
        self.target_gear = self.gear
        self.phase = IDLE

    def step(self, m: Measurements):
        for s in self.scenario.shifts:
            if s.t <= m.t:
                self.gear = self.target_gear = s.to_gear
        return self.scenario.commands_at(m.t)
