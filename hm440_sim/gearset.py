"""The two coupled planetary sets of the HM440, by the Lagrange method (seed 4.1.3-4.1.4).

Generalized coordinates q = (theta_1, theta_2): theta_1 is carrier-2/ring-1 (the
output, C2R1), theta_2 is carrier-1/ring-2 (C1R2), as in (4.36)-(4.66).

Everything here is derived from the parameter file:

* the no-slip mesh constraints (4.36)-(4.39), written with tooth counts (the
  pitch radii are proportional to them; the file's radii are checked against
  the teeth), give the kinematic matrix C_G (4.66) that maps q_dot to
  (alpha_1, gamma_1, alpha_2, gamma_2) dot;
* the kinetic energy (4.44)-(4.49) is assembled body by body as
  1/2 q_dot^T E_G q_dot, so E_G (4.65) is a sum of inertia * c c^T terms;
* the virtual work (4.56) gives B_G (4.65): the columns are the velocity rows of
  the bodies that receive external torques (S1, C1R2, S2, C2R1);
* H_G (4.121) and D (4.123) follow.

One deliberate difference from the seed: a pinion's spin kinetic energy uses its
absolute angular velocity (spin relative to the carrier plus the carrier's
rotation), where (4.46)/(4.49) use the relative spin gamma. That changes the
entries of E_G by 0.3-0.6 % (n I_P A_3 and n I_P A_6 terms; tests/test_gearset.py
compares it with the seed's closed form).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ConfigError, ParamSection

# Rotating members the friction elements and the driveline attach to. "case" is
# the transmission housing (speed 0) and "turbine" the transmission input.
GEAR_BODIES = ("sun1", "pinion1", "carrier1_ring2", "carrier2_ring1", "sun2", "pinion2")


@dataclass(frozen=True)
class GearsetParams:
    teeth: dict
    radius: dict
    inertia_sun1: float
    inertia_sun2: float
    inertia_carrier1_ring2: float
    inertia_carrier2_ring1: float
    inertia_pinion1: float
    inertia_pinion2: float
    mass_pinion1: float
    mass_pinion2: float
    count_pinion1: int
    count_pinion2: int

    @classmethod
    def from_config(cls, sec: ParamSection) -> "GearsetParams":
        names = ("sun1", "ring1", "pinion1", "sun2", "ring2", "pinion2")
        teeth = {n: sec.integer(f"teeth_{n}") for n in names}
        radius = {n: sec.number(f"radius_{n}", positive=True) for n in names}
        tolerance = sec.number("radius_tolerance", positive=True)
        for s in ("1", "2"):
            if teeth["ring" + s] != teeth["sun" + s] + 2 * teeth["pinion" + s]:
                raise ConfigError(sec.path, f"{sec.prefix}.teeth_ring{s}",
                                  f"N_R{s} must equal N_S{s} + 2 N_P{s} (Table 4.2)")
            module = radius["sun" + s] / teeth["sun" + s]
            for part in ("ring", "pinion"):
                expected = module * teeth[part + s]
                if abs(radius[part + s] - expected) > tolerance * expected:
                    raise ConfigError(sec.path, f"{sec.prefix}.radius_{part}{s}",
                                      f"{radius[part + s]} m does not match the tooth count "
                                      f"({expected:.6f} m at the sun's module)")
        return cls(
            teeth=teeth, radius=radius,
            inertia_sun1=sec.number("inertia_sun1", positive=True),
            inertia_sun2=sec.number("inertia_sun2", positive=True),
            inertia_carrier1_ring2=sec.number("inertia_carrier1_ring2", positive=True),
            inertia_carrier2_ring1=sec.number("inertia_carrier2_ring1", positive=True),
            inertia_pinion1=sec.number("inertia_pinion1", minimum=0.0),
            inertia_pinion2=sec.number("inertia_pinion2", minimum=0.0),
            mass_pinion1=sec.number("mass_pinion1", minimum=0.0),
            mass_pinion2=sec.number("mass_pinion2", minimum=0.0),
            count_pinion1=sec.integer("count_pinion1"),
            count_pinion2=sec.integer("count_pinion2"),
        )


@dataclass(frozen=True)
class GearsetModel:
    """Matrices of (4.65), (4.66), (4.121), (4.123) and the body velocity rows."""

    E_G: np.ndarray          # 2x2 mass matrix
    B_G: np.ndarray          # 2x4 input matrix for (T_S1, T_C1R2, T_S2, T_C2R1)
    C_G: np.ndarray          # 4x2: (alpha1, gamma1, alpha2, gamma2) dot = C_G q_dot
    H_G: np.ndarray          # 2x2: (sun1, sun2) accelerations from q_ddot
    D: np.ndarray            # 4x4 (4.123)
    body_rows: dict          # body name -> velocity row (length 2) in q_dot

    def speeds(self, q_dot: np.ndarray) -> dict:
        return {name: float(row @ q_dot) for name, row in self.body_rows.items()}


def kinematic_matrix(teeth: dict) -> np.ndarray:
    """C_G from the mesh constraints (4.36)-(4.39), with radii in proportion to teeth.

    Unknowns u = (alpha1, gamma1, alpha2, gamma2) dot, gamma = pinion spin relative
    to its carrier; knowns q = (theta1, theta2) dot.  A u = B q.
    """
    s1, r1, p1 = teeth["sun1"], teeth["ring1"], teeth["pinion1"]
    s2, r2, p2 = teeth["sun2"], teeth["ring2"], teeth["pinion2"]
    A = np.array([
        [s1, p1, 0.0, 0.0],      # (4.36): s1*th2 - p1*g1 = s1*a1
        [0.0, -p1, 0.0, 0.0],    # (4.37): (s1 + 2 p1)*th2 + p1*g1 = r1*th1
        [0.0, 0.0, s2, p2],      # (4.38): s2*th1 - p2*g2 = s2*a2
        [0.0, 0.0, 0.0, -p2],    # (4.39): (s2 + 2 p2)*th1 + p2*g2 = r2*th2
    ], dtype=float)
    B = np.array([
        [0.0, s1],
        [-r1, s1 + 2 * p1],
        [s2, 0.0],
        [s2 + 2 * p2, -r2],
    ], dtype=float)
    return np.linalg.solve(A, B)


def build_gearset(p: GearsetParams) -> GearsetModel:
    C_G = kinematic_matrix(p.teeth)
    e1, e2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    rows = {
        "carrier2_ring1": e1,
        "carrier1_ring2": e2,
        "sun1": C_G[0],
        "pinion1_spin": C_G[1],
        "sun2": C_G[2],
        "pinion2_spin": C_G[3],
    }
    orbit1 = p.radius["sun1"] + p.radius["pinion1"]
    orbit2 = p.radius["sun2"] + p.radius["pinion2"]
    # (inertia, velocity row) for every kinetic-energy term (4.44)-(4.49)
    terms = [
        (p.inertia_sun1, rows["sun1"]),
        (p.inertia_carrier1_ring2, rows["carrier1_ring2"]),
        (p.count_pinion1 * p.inertia_pinion1, rows["pinion1_spin"] + rows["carrier1_ring2"]),
        (p.count_pinion1 * p.mass_pinion1 * orbit1 ** 2, rows["carrier1_ring2"]),
        (p.inertia_sun2, rows["sun2"]),
        (p.inertia_carrier2_ring1, rows["carrier2_ring1"]),
        (p.count_pinion2 * p.inertia_pinion2, rows["pinion2_spin"] + rows["carrier2_ring1"]),
        (p.count_pinion2 * p.mass_pinion2 * orbit2 ** 2, rows["carrier2_ring1"]),
    ]
    with np.errstate(over="ignore", invalid="ignore"):      # absurd inertias: Kinematics refuses them
        E_G = sum(inertia * np.outer(row, row) for inertia, row in terms)
    B_G = np.column_stack([rows["sun1"], rows["carrier1_ring2"], rows["sun2"], rows["carrier2_ring1"]])
    H_G = np.vstack([rows["sun1"], rows["sun2"]])
    EinvB = np.linalg.solve(E_G, B_G)
    D = np.vstack([EinvB, H_G @ EinvB])
    return GearsetModel(E_G=E_G, B_G=B_G, C_G=C_G, H_G=H_G, D=D, body_rows=rows)


# Gears of Table 4.1: the elements that carry torque (over-running sprags excluded).
GEAR_ELEMENTS = {
    "N": (),
    "1": ("c1", "b12"),
    "2": ("c2", "b12"),
    "3": ("c2", "c3"),
    "4": ("c2", "c4"),
    "R": ("c1", "br"),
}
