"""What the TCU believes about the transmission: element capacities and the converter.

The TCU builds its models from its own parameter tree (its *belief*, by default the
same file as the plant's truth; ``--set-belief`` changes it alone), with the plant's
component functions, so a model and the plant differ only where their values do:

* kinematics (ratios, slips, shift models): :mod:`hm440_sim.kinematics`;
* :class:`ElementModel` -- torque capacity per unit pressure of each element (4.79)
  with mu(dw) (6.11): :func:`hm440_sim.friction.torque_box` at one pascal, the
  applied clutch in series with a sprag counting in both directions;
* :class:`TurbineTorqueEstimator` -- turbine torque from the measured engine and
  turbine speeds through the converter characteristic (3.18)-(3.19),
  :func:`hm440_sim.converter.converter_torques`, the estimate production TCUs make
  from the converter map (seed ref. [73]).
"""
from __future__ import annotations

import numpy as np

from hm440_sim import converter
from hm440_sim.config import ParamTree
from hm440_sim.friction import ELEMENTS, KIND_CLUTCH, KIND_SPRAG_NEGATIVE, KIND_SPRAG_POSITIVE, FrictionLaw, \
    elements_from_config, friction_coefficient, torque_box
from hm440_sim.jit import njit

EIDX = {e: k for k, e in enumerate(ELEMENTS)}


class ElementModel:
    """Torque per unit pressure of each element, with the believed friction law (6.11).

    ``geometry`` (elements x: kind, radius, surfaces, wrap angle, energizing, clamp force
    per pascal) and ``mu`` (A, B, C) are what the compiled laws read (element_pressure_for)."""

    def __init__(self, params: ParamTree):
        rows, _ = elements_from_config(params.section("friction"))
        self.law = FrictionLaw.from_params(params)
        sprags = (KIND_SPRAG_POSITIVE, KIND_SPRAG_NEGATIVE)
        self.geometry = np.array([(KIND_CLUTCH if r["kind"] in sprags else float(r["kind"]), float(r["radius"]),
                                   float(r["surfaces"]), float(r["wrap_angle"]), float(r["energizing"]),
                                   float(r["area"])) for r in rows])
        self.mu = np.array([self.law.mu_a, self.law.mu_b, self.law.mu_c])

    def torque_per_pressure(self, element: str, torque_sign: float, slip: float) -> float:
        """N*m per Pa for a torque of the given sign, at the given slip."""
        return element_torque_per_pressure(self.geometry, self.mu, EIDX[element], torque_sign, slip)

    def pressure_for(self, element: str, torque: float, slip: float) -> float:
        """Pressure (Pa) at which the element's capacity equals |torque|."""
        return element_pressure_for(self.geometry, self.mu, EIDX[element], torque, slip)


@njit
def element_torque_per_pressure(geometry, mu, k, torque_sign, slip):
    """ElementModel.torque_per_pressure of element index ``k`` (4.79), (6.11)."""
    g = geometry[k]
    lo, hi = torque_box(g[0], g[1], g[2], g[3], g[4], g[5], friction_coefficient(mu[0], mu[1], mu[2], slip))
    return hi if torque_sign > 0.0 else -lo


@njit
def element_pressure_for(geometry, mu, k, torque, slip):
    """ElementModel.pressure_for of element index ``k``."""
    if torque == 0.0:
        return 0.0
    return abs(torque) / element_torque_per_pressure(geometry, mu, k, 1.0 if torque > 0.0 else -1.0, slip)


class TurbineTorqueEstimator:
    """T_t from (w_e, w_t) by the converter fits (3.18)-(3.19) of the believed converter;
    ``records`` (one converter record) is what the compiled laws read."""

    def __init__(self, params: ParamTree):
        self.record = converter.params_from_config(params.section("converter"))
        self.records = np.array([self.record])

    def __call__(self, w_e: float, w_t: float) -> float:
        return converter.converter_torques(self.record, w_e, w_t)[1]
