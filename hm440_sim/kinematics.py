"""The one kinematics of the HM440: member speeds, gear ratios, slips, friction-row
Jacobian, mass matrix and the two-degree-of-freedom shift models.

The plant (powertrain.py), the TCU, the observer and the metrics all build a
:class:`Kinematics` from their own parameter tree and read every speed relation
from it; nothing else derives a ratio or a member row.

Members (friction.MEMBERS) move as rows over (w_turbine, w_C2R1, w_C1R2): the
turbine and the two carrier/ring assemblies are coordinates, the suns follow
from the mesh constraints (gearset.body_rows, (4.36)-(4.39)), the case is at
rest. The mechanism velocities of the plant add the wheel:
v = (w_turbine, w_C2R1, w_C1R2, w_wheel), M = blockdiag(I_t, E_G, I_V) (4.65).

Friction rows (J, dw = J v): C1 C2 C3 C4 B12 BR (slip = side a - side b,
(4.102)-(4.117)), then the road's rolling resistance on the wheel, then the
stiff-shaft constraint w_C2R1 / R_FD - w_wheel = 0.

A gear locks its Table 4.1 elements: the null space of their rows gives every
member's speed per unit output speed (``per_output``), hence the ratios.

:class:`ShiftModel`: a shift a -> b keeps one element locked in both gears (B12
in 1-2/2-1, C2 in the others), so the gear set moves with two degrees of freedom
(w_t, w_out) and every slip is alpha w_t + beta w_out, alpha = (d_a - d_b) /
(r_a - r_b). An element's torque T acts on the turbine coordinate (output held)
as -alpha T (virtual power), so J_in dw_t/dt + J_io dw_out/dt = T_t - sum_e alpha_e T_e, J_in
the turbine and gear-set inertia reflected to the turbine, J_io its coupling to
the output coordinate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from . import converter, driveline
from .config import ConfigError, ParamTree
from .friction import ELEMENTS, KINDS, MEMBERS, elements_from_config
from .gearset import GEAR_ELEMENTS, GearsetParams, build_gearset
from .identity_cache import IdentityCache

# friction rows after the six elements
ROW_ROAD, ROW_STIFF_SHAFT = 6, 7
N_ROWS = 8
N_VELOCITIES = 4                       # (turbine, C2R1, C1R2, wheel)
RATIO_GEARS = ("1", "2", "3", "4", "R")
MAX_INERTIA_SPREAD = 1e12      # largest / smallest eigenvalue of M: beyond it a value is absurd (~1e5 here)


def member_rows(gear) -> dict:
    """Speed of every member as a row over (w_turbine, w_C2R1, w_C1R2); the case is at rest."""
    return {
        "turbine": np.array([1.0, 0.0, 0.0]),
        "carrier2_ring1": np.array([0.0, 1.0, 0.0]),
        "carrier1_ring2": np.array([0.0, 0.0, 1.0]),
        "sun1": np.concatenate([[0.0], gear.body_rows["sun1"]]),
        "sun2": np.concatenate([[0.0], gear.body_rows["sun2"]]),
        "case": np.zeros(3),
    }


def null_space(rows: list[np.ndarray]) -> np.ndarray:
    """The one speed direction (turbine, theta1, theta2) the constraint rows allow."""
    A = np.vstack(rows)
    _, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > 1e-10 * s[0]))
    if A.shape[1] - rank != 1:
        raise ValueError(f"constraints leave {A.shape[1] - rank} degrees of freedom, expected 1")
    return vt[-1]


KINEMATICS_SECTIONS = ("gearset", "driveline", "converter")    # what Kinematics._build reads, with friction.elements
_KINEMATICS = IdentityCache(32)


@dataclass(frozen=True)
class Kinematics:
    """Speed relations and the mass matrix of the transmission, from one parameter tree."""

    rows: Mapping[str, np.ndarray]                  # member -> row over (w_t, w_C2R1, w_C1R2)
    connects: Mapping[str, tuple]                   # element -> (side a, side b)
    kinds: Mapping[str, str]                        # element -> clutch | sprag_positive | ...
    per_output: Mapping[str, Mapping[str, float]]   # gear -> member -> speed / output speed
    final_drive_ratio: float
    wheel_radius: float
    mass_matrix: np.ndarray                         # 4x4 over the mechanism velocities (4.65)
    sun_rows: np.ndarray                            # 2x2: (sun1, sun2) speeds over (theta1, theta2)

    @classmethod
    def from_params(cls, params: ParamTree) -> "Kinematics":
        """The kinematics of ``params`` (cached on the sections it reads: trees made by
        with_overrides share every section no override touched, so a study's runs, which
        sample friction coefficients but not the elements, build it once)."""
        friction = params.raw.get("friction")
        nodes = tuple(params.raw.get(name) for name in KINEMATICS_SECTIONS) + (
            friction.get("elements") if isinstance(friction, Mapping) else None,)
        return _KINEMATICS.get(nodes, lambda: cls._build(params))

    @classmethod
    def _build(cls, params: ParamTree) -> "Kinematics":
        gear = build_gearset(GearsetParams.from_config(params.section("gearset")))
        elements, connects = elements_from_config(params.section("friction"))
        names = {code: name for name, code in KINDS.items()}
        kinds = {e: names[int(elements[k]["kind"])] for k, e in enumerate(ELEMENTS)}
        rows = member_rows(gear)
        per_output = {}
        for g, locked in GEAR_ELEMENTS.items():
            if g == "N":
                continue
            v = cls._locked(rows, connects, locked)
            per_output[g] = {m: float(rows[m] @ v) for m in MEMBERS}
        dp = driveline.params_from_config(params.section("driveline"))
        cp = converter.params_from_config(params.section("converter"))
        M = np.zeros((N_VELOCITIES, N_VELOCITIES))
        M[0, 0] = cp.inertia_turbine
        M[1:3, 1:3] = gear.E_G
        M[3, 3] = dp.inertia_vehicle
        sun_rows = np.ascontiguousarray(np.vstack([gear.body_rows["sun1"], gear.body_rows["sun2"]]))
        with np.errstate(all="ignore"):
            eig = np.linalg.eigvalsh(M) if np.all(np.isfinite(M)) else np.array([np.nan])
            sane = bool(np.all(eig > 0.0) and eig.max() / eig.min() < MAX_INERTIA_SPREAD) and all(
                math.isfinite(v) for speeds in per_output.values() for v in speeds.values())
        if not sane:
            raise ConfigError(params.path, "gearset, converter.inertia_turbine, driveline",
                              "these inertias and tooth counts give no finite, positive-definite mass matrix "
                              "(a value too large or too small?)")
        return cls(rows, dict(connects), kinds, per_output, float(dp.final_drive_ratio), float(dp.wheel_radius),
                   M, sun_rows)

    @staticmethod
    def _locked(rows, connects, elements) -> np.ndarray:
        v = null_space([rows[connects[e][0]] - rows[connects[e][1]] for e in elements])
        return v / v[1]

    # ---------------------------------------------------------------- gears
    def gear_speeds(self, gear: str) -> np.ndarray:
        """(w_turbine, w_C2R1, w_C1R2) per unit w_C2R1 with ``gear``'s elements locked."""
        return self._locked(self.rows, self.connects, GEAR_ELEMENTS[gear])

    def ratio(self, gear: str) -> float:
        """Turbine-to-output (carrier-2/ring-1) speed ratio of ``gear``."""
        return self.per_output[gear]["turbine"]

    def ratios(self) -> dict:
        """Every gear's ratio (reverse negative) and sun-1 per turbine in 2nd (Table 6.1's 1.863)."""
        out = {g: float(self.gear_speeds(g)[0]) for g in RATIO_GEARS}
        v2 = self.gear_speeds("2")
        out["sun1_per_turbine_2nd"] = float(self.rows["sun1"][1:] @ v2[1:3] / v2[0])
        return out

    # ---------------------------------------------------------------- slips
    def difference(self, gear: str, desired: str, reference: str, factor: float = 1.0) -> float:
        """(factor * w_desired - w_reference) per unit output speed in ``gear``."""
        m = self.per_output[gear]
        return factor * m[desired] - m[reference]

    def slip(self, gear: str, element: str) -> float:
        """An element's slip per unit output speed in ``gear``."""
        a, b = self.connects[element]
        return self.difference(gear, a, b)

    def slips(self, speeds: Mapping[str, np.ndarray]) -> dict:
        """Slip w_a - w_b of every element from member speeds keyed by member name (the
        case is at rest); elements whose members are missing from ``speeds`` are left out."""
        def speed(member):
            return 0.0 if member == "case" else np.asarray(speeds[member], dtype=float)
        return {element: speed(a) - speed(b) for element, (a, b) in self.connects.items()
                if all(m == "case" or m in speeds for m in (a, b))}

    def is_sprag(self, element: str) -> bool:
        return self.kinds[element].startswith("sprag")

    # ---------------------------------------------------------------- the mechanism
    def member_row(self, member: str) -> np.ndarray:
        """A member's speed as a row over the mechanism velocities (the wheel's entry is 0)."""
        return np.concatenate([self.rows[member], [0.0]])

    def jacobian(self) -> np.ndarray:
        """J (N_ROWS x 4): element slips, the wheel (rolling resistance), the stiff shaft."""
        J = np.zeros((N_ROWS, N_VELOCITIES))
        for k, name in enumerate(ELEMENTS):
            a, b = self.connects[name]
            J[k] = self.member_row(a) - self.member_row(b)
        J[ROW_ROAD] = [0.0, 0.0, 0.0, 1.0]
        J[ROW_STIFF_SHAFT] = [0.0, 1.0 / self.final_drive_ratio, 0.0, -1.0]
        return J


@dataclass(frozen=True)
class ShiftModel:
    """Two-degree-of-freedom view of a shift a -> b (module docstring)."""

    from_gear: str
    to_gear: str
    r_from: float
    r_to: float
    alpha: Mapping[str, float]      # element -> d slip / d w_t at constant output
    inertia: float                  # J_in, kg m^2, on the turbine coordinate
    beta: Mapping[str, float]       # element -> d slip / d w_out at constant turbine speed
    coupling: float                 # J_io, kg m^2: J_in dw_t/dt + J_io dw_out/dt = T_t - sum alpha T

    @classmethod
    def build(cls, kin: Kinematics, a: str, b: str) -> "ShiftModel":
        r_a, r_b = kin.ratio(a), kin.ratio(b)
        alpha = {e: (kin.slip(a, e) - kin.slip(b, e)) / (r_a - r_b) for e in ELEMENTS}
        beta = {e: kin.slip(a, e) - alpha[e] * r_a for e in ELEMENTS}
        # (turbine, c2r1, c1r2) per unit w_t at constant output, and per unit w_out at constant w_t
        c1r2 = (kin.per_output[a]["carrier1_ring2"] - kin.per_output[b]["carrier1_ring2"]) / (r_a - r_b)
        t = np.array([1.0, 0.0, c1r2])
        o = np.array([0.0, 1.0, kin.per_output[a]["carrier1_ring2"] - c1r2 * r_a])
        inertia = np.ascontiguousarray(kin.mass_matrix[:3, :3])      # (turbine, C2R1, C1R2)
        return cls(a, b, r_a, r_b, alpha, float(t @ inertia @ t), beta, float(t @ inertia @ o))
