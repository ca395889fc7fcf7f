"""What the TCU knows about the transmission: design data, not plant state.

* :class:`Kinematics` -- from the tooth counts and the members each element
  joins (``gearset``, ``friction.elements.*.connects``): the speed of every
  measured member per unit output speed in each gear, hence gear ratios and the
  value any speed difference takes in a gear.
* :class:`ShiftModel` -- a shift between gears a and b happens with one element
  locked in both (B12 in 1-2/2-1, C2 in the others), so the gear set moves
  with two degrees of freedom, (w_t, w_out). Every member speed and every slip
  is then ``alpha * w_t + beta * w_out``; alpha follows from the two gears'
  per-output speeds: alpha = (d_a - d_b) / (r_a - r_b). An element's torque T
  acts on the turbine coordinate (output held) as -alpha T (virtual power), so,
  neglecting the output's acceleration over a shift,

      J_in dw_t/dt = T_t - sum_e alpha_e T_e

  with J_in the turbine inertia plus the gear set's, reflected to the turbine
  coordinate (from E_G). That gives the torque an oncoming element must carry
  for a planned turbine acceleration, and what an off-going one must keep.
* :class:`ElementModel` -- torque capacity per unit pressure of each element
  (4.79) with the nominal mu(dw) (6.11): clutches A r n mu, bands A r
  (e^{mu alpha} - 1) in the self-energizing direction and A r (1 - e^{-mu alpha})
  in the other.
* :class:`TurbineTorqueEstimator` -- turbine torque from the measured engine
  and turbine speeds through the converter characteristic (3.18)-(3.19), the
  estimate production TCUs make from the converter map (seed ref. [73]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from hm440_sim.config import ParamTree
from hm440_sim.friction import ELEMENTS, KINDS, MEMBERS, elements_from_config
from hm440_sim.gearset import GEAR_ELEMENTS, GearsetParams, build_gearset, locked_speeds, member_rows


@dataclass(frozen=True)
class Kinematics:
    """Member speeds per unit output speed (carrier-2/ring-1) in every gear."""

    per_output: Mapping[str, Mapping[str, float]]   # gear -> member -> speed / output speed
    connects: Mapping[str, tuple]                   # element -> (side a, side b)
    kinds: Mapping[str, str]                        # element -> clutch | sprag_positive | ...
    final_drive_ratio: float
    wheel_radius: float
    inertia_matrix: np.ndarray                      # 3x3 over (turbine, c2r1, c1r2)

    def ratio(self, gear: str) -> float:
        return self.per_output[gear]["turbine"]

    def difference(self, gear: str, desired: str, reference: str, factor: float = 1.0) -> float:
        """(factor * w_desired - w_reference) per unit output speed in ``gear``."""
        m = self.per_output[gear]
        return factor * m[desired] - m[reference]

    def slip(self, gear: str, element: str) -> float:
        a, b = self.connects[element]
        return self.difference(gear, a, b)

    def is_sprag(self, element: str) -> bool:
        return self.kinds[element].startswith("sprag")

    @classmethod
    def from_params(cls, params: ParamTree) -> "Kinematics":
        gear = build_gearset(GearsetParams.from_config(params.section("gearset")))
        rows_elem, members = elements_from_config(params.section("friction"))
        inv_kinds = {v: k for k, v in KINDS.items()}
        kinds = {e: inv_kinds[int(rows_elem[k]["kind"])] for k, e in enumerate(ELEMENTS)}
        rows = member_rows(gear)
        per_output = {}
        for g, elems in GEAR_ELEMENTS.items():
            if g == "N":
                continue
            v = locked_speeds(rows, members, elems)
            per_output[g] = {m: float(rows[m] @ v) for m in MEMBERS}
        dl = params.section("driveline")
        M = np.zeros((3, 3))
        M[0, 0] = params.section("converter").number("inertia_turbine", positive=True)
        M[1:, 1:] = gear.E_G
        return cls(per_output, dict(members), kinds, dl.number("final_drive_ratio", positive=True),
                   dl.number("wheel_radius", positive=True), M)


@dataclass(frozen=True)
class ShiftModel:
    """Two-degree-of-freedom view of a shift a -> b (see the module docstring)."""

    from_gear: str
    to_gear: str
    r_from: float
    r_to: float
    alpha: Mapping[str, float]      # element -> d slip / d w_t at constant output
    inertia: float                  # J_in, kg m^2, on the turbine coordinate

    @classmethod
    def build(cls, kin: Kinematics, a: str, b: str) -> "ShiftModel":
        r_a, r_b = kin.ratio(a), kin.ratio(b)
        alpha = {e: (kin.slip(a, e) - kin.slip(b, e)) / (r_a - r_b) for e in ELEMENTS}
        # (turbine, c2r1, c1r2) per unit w_t at constant output
        c1r2 = (kin.per_output[a]["carrier1_ring2"] - kin.per_output[b]["carrier1_ring2"]) / (r_a - r_b)
        t = np.array([1.0, 0.0, c1r2])
        return cls(a, b, r_a, r_b, alpha, float(t @ kin.inertia_matrix @ t))


class ElementModel:
    """Torque per unit pressure of each element, nominal friction (6.11)."""

    def __init__(self, params: ParamTree):
        fric = params.section("friction")
        rows, _ = elements_from_config(fric)
        self.mu = (fric.number("mu_a", minimum=0.0), fric.number("mu_b", minimum=0.0),
                   fric.number("mu_c", minimum=0.0))
        self._rows = {e: rows[k] for k, e in enumerate(ELEMENTS)}
        self._geom = {e: (float(r["kind"]), float(r["area"]) * float(r["radius"]) * float(r["surfaces"]),
                          float(r["wrap_angle"]), float(r["energizing"])) for e, r in self._rows.items()}

    def friction(self, slip: float) -> float:
        a, b, c = self.mu
        return a + b * math.exp(-c * abs(slip))

    def torque_per_pressure(self, element: str, torque_sign: float, slip: float) -> float:
        """N*m per Pa for a torque of the given sign, at the given slip."""
        kind, arn, wrap, energizing = self._geom[element]
        mu = self.friction(slip)
        if kind == KINDS["band"]:
            g = math.exp(mu * wrap)
            return arn * ((g - 1.0) if torque_sign * energizing > 0.0 else (1.0 - 1.0 / g))
        return arn * mu

    def pressure_for(self, element: str, torque: float, slip: float) -> float:
        """Pressure (Pa) at which the element's capacity equals |torque|."""
        if torque == 0.0:
            return 0.0
        return abs(torque) / self.torque_per_pressure(element, 1.0 if torque > 0.0 else -1.0, slip)


class TurbineTorqueEstimator:
    """T_t from (w_e, w_t) by the converter fits (3.18)-(3.19), as converter.py."""

    FIELDS = ("pump_ee", "pump_et", "pump_tt", "turbine_ee", "turbine_et", "turbine_tt",
              "coupling_ee", "coupling_et", "coupling_tt", "ratio_coupling")

    def __init__(self, params: ParamTree):
        sec = params.section("converter")
        for name in self.FIELDS:
            setattr(self, name, sec.number(name))

    def __call__(self, w_e: float, w_t: float) -> float:
        wp = w_e if w_e > 0.0 else 0.0
        wt = w_t if w_t > 0.0 else 0.0
        if wt <= wp:
            if wt < self.ratio_coupling * wp:
                return self.turbine_ee * wp * wp + self.turbine_et * wp * wt + self.turbine_tt * wt * wt
            return self.coupling_ee * wp * wp + self.coupling_et * wp * wt + self.coupling_tt * wt * wt
        if wp >= self.ratio_coupling * wt:
            t = self.coupling_ee * wt * wt + self.coupling_et * wt * wp + self.coupling_tt * wp * wp
        else:
            t = self.pump_ee * wt * wt + self.pump_et * wt * wp + self.pump_tt * wp * wp
        return -t
