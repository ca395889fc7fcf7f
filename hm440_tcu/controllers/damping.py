"""Active damping of the drive-shaft mode through a slipping element (docs/model.md,
"The PID shift law in detail"): the PID and the sliding-mode laws both use it.

The seed's mu(dw) (6.11) falls with slip, so an element slipping through a shift
damps the ~12 Hz drive-shaft mode negatively. The slipping element's torque is
modulated to put -D (w_out - R_FD w_wheel) on the output coordinate (the shaft's
twist rate), led by the actuator's lag (1 + tau s) so that it arrives in phase.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ParamTree
from hm440_sim.jit import njit

from ..params import I_OUTPUT, I_WHEEL, tcu_section


@dataclass(frozen=True)
class ShiftControlSettings:
    """``tcu.shift_control`` (the damping and the sync latch every closed-loop law shares)
    and ``tcu.sequencer.sync_progress``; units and reasons in hm440.yaml."""

    shaft_damping: float            # N*m*s/rad
    shaft_damping_filter: float     # s
    sync_slip: float                # rad/s
    sync_progress: float            # 1

    @classmethod
    def from_params(cls, params: ParamTree) -> "ShiftControlSettings":
        sec = tcu_section(params)
        shared = sec.sub("shift_control")
        return cls(shared.number("shaft_damping", minimum=0.0), shared.number("shaft_damping_filter", minimum=0.0),
                   shared.number("sync_slip", minimum=0.0),
                   sec.sub("sequencer").number("sync_progress", minimum=0.0, maximum=1.0))


SHAFT_PREVIOUS, SHAFT_RATE, SHAFT_STARTED = range(3)     # ShaftDamping.state
SHAFT_STATE_SIZE = 3


class ShaftDamping:
    """D (twist rate + tau d(twist rate)/dt) on the output coordinate, N*m; the derivative
    through a first-order low-pass of ``rate_filter`` s. Settings in ``settings`` (damping,
    lead, rate filter, dt, final drive ratio), state in ``state`` (SHAFT_*): the arrays the
    compiled laws read (shaft_damping_torque)."""

    __slots__ = ("settings", "state")

    def __init__(self, damping: float, lead: float, rate_filter: float, dt: float, final_drive_ratio: float):
        self.settings = np.array([damping, lead, rate_filter, dt, final_drive_ratio], dtype=float)
        self.state = np.zeros(SHAFT_STATE_SIZE)

    def output_torque(self, speeds) -> float:
        """Update with the state's measured speeds; the damping torque on the output
        coordinate (an element with slip beta w_out per unit output speed carries it as
        this over beta)."""
        return shaft_damping_torque(self.settings, self.state, np.asarray(speeds, dtype=float))


@njit
def shaft_damping_torque(settings, state, speeds):
    """ShaftDamping.output_torque on its arrays."""
    damping, lead, rate_filter, dt, final_drive_ratio = settings[0], settings[1], settings[2], settings[3], settings[4]
    osc = speeds[I_OUTPUT] - final_drive_ratio * speeds[I_WHEEL]
    if state[SHAFT_STARTED] == 0.0:
        state[SHAFT_PREVIOUS] = osc
        state[SHAFT_STARTED] = 1.0
    raw_rate = (osc - state[SHAFT_PREVIOUS]) / dt
    state[SHAFT_PREVIOUS] = osc
    state[SHAFT_RATE] += (raw_rate - state[SHAFT_RATE]) * (dt / (rate_filter + dt))
    return damping * (osc + lead * state[SHAFT_RATE])
