"""Friction elements of the HM440: C1 C2 C3 C4 (clutches) and B12 BR (bands).

Topology (seed 4.8): each element joins two members, side ``a`` and side ``b``,
and its slip is dw = w_a - w_b (4.102)-(4.117); its torque T acts +T on side b
and -T on side a. In the generalized coordinates of the mechanism that is a
Jacobian row J (dw = J v) and a generalized force -J^T T, so friction always
takes power T*dw >= 0 out of the system when it opposes the slip.

Torque limits at a given slip (the *box* [lo, hi] that T must lie in):

* clutch (two-way, C2 C4): |T| <= F r n mu                                  (4.79)
* sprag_positive (C1): 0 <= T <= F r n mu; the sprag free-wheels for T < 0
* sprag_negative (C3): -F r n mu <= T <= 0                        (4.103), (4.111)
* band (B12 BR): F r (e^{mu alpha} - 1) in the self-energizing direction (4.79),
  F r (1 - e^{-mu alpha}) in the other (capstan law; the seed notes bands hold
  more in one direction than the other, section 4.8).

F is the clamp force from the actuator (hydraulics.py). mu = A + B exp(-C|dw|)
(6.11) for the Woods model; the classical model (4.77) takes torque capacity as
its input and uses the constant mu at zero slip only to convert it for bands'
weak direction.

How the modes are solved is in hybrid.py (generic) and powertrain.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import ConfigError, ParamSection, ParamTree, settings_from_section
from .jit import njit, record_rows

ELEMENTS = ("c1", "c2", "c3", "c4", "b12", "br")
KINDS = {"clutch": 0, "sprag_positive": 1, "sprag_negative": 2, "band": 3}
KIND_CLUTCH, KIND_SPRAG_POSITIVE, KIND_SPRAG_NEGATIVE, KIND_BAND = 0, 1, 2, 3

# Woods modes (Table 4.4), plus 0 for an element that carries nothing.
MODE_OPEN, MODE_IN_MOTION, MODE_CAPTURED_ACCELERATING, MODE_CAPTURED_STATIC = 0, 1, 2, 3
MODE_NAMES = {0: "open", 1: "in-motion", 2: "captured-accelerating", 3: "captured-static"}

FRICTION_MODELS = {"classical": 0, "woods": 1}
MODEL_CLASSICAL, MODEL_WOODS = 0, 1

ELEMENT_DTYPE = np.dtype([("kind", np.float64), ("radius", np.float64), ("surfaces", np.float64),
                          ("area", np.float64), ("wrap_angle", np.float64),
                          ("energizing", np.float64)], align=True)

# Members an element may join; "case" is the housing (speed 0).
MEMBERS = ("turbine", "sun1", "carrier1_ring2", "sun2", "carrier2_ring1", "case")


def elements_from_config(sec: ParamSection):
    """Structured array (one row per element, in ELEMENTS order) and each element's members."""
    table = sec.sub("elements")
    rows = np.zeros(len(ELEMENTS), dtype=ELEMENT_DTYPE)
    members = {}
    for k, name in enumerate(ELEMENTS):
        e = table.sub(name)
        kind = e.choice("kind", tuple(KINDS))
        rows[k]["kind"] = KINDS[kind]
        rows[k]["radius"] = e.number("radius", positive=True)
        rows[k]["surfaces"] = e.integer("surfaces")
        rows[k]["area"] = e.number("area", positive=True)
        if kind == "band":
            rows[k]["wrap_angle"] = e.number("wrap_angle", positive=True, maximum=4 * math.pi)
            energizing = e.number("energizing")
            if energizing not in (1.0, -1.0):
                raise ConfigError(sec.path, f"{e.prefix}.energizing", "must be +1 or -1")
            rows[k]["energizing"] = energizing
        pair = e.node.get("connects")
        field = f"{e.prefix}.connects"
        if not isinstance(pair, dict) or not isinstance(pair.get("value"), list) \
                or len(pair["value"]) != 2 or any(m not in MEMBERS for m in pair["value"]):
            raise ConfigError(sec.path, field, f"expected value: [side_a, side_b] from {', '.join(MEMBERS)}")
        members[name] = tuple(pair["value"])
    return record_rows(rows), members


@dataclass(frozen=True)
class FrictionLaw:
    """mu = A + B exp(-C |dw|) (6.11): the one reader of ``friction.mu_a/b/c``. The plant
    builds it from its truth, the TCU and the observer from their belief."""

    mu_a: float
    mu_b: float
    mu_c: float

    @classmethod
    def from_params(cls, params: ParamTree) -> "FrictionLaw":
        return settings_from_section(cls, params.section("friction"))

    @property
    def at_rest(self) -> float:
        """mu at zero slip, A + B (the classical model's constant mu)."""
        return self.mu_a + self.mu_b

    def coefficient(self, slip: float) -> float:
        return friction_coefficient(self.mu_a, self.mu_b, self.mu_c, slip)


@njit
def friction_coefficient(mu_a, mu_b, mu_c, slip):
    """mu = A + B exp(-C |dw|) (6.11)."""
    return mu_a + mu_b * math.exp(-mu_c * abs(slip))


@njit
def band_factors(mu, wrap_angle):
    """(energizing, de-energizing) capstan factors: e^{mu a} - 1 and 1 - e^{-mu a}."""
    g = math.exp(mu * wrap_angle)
    return g - 1.0, 1.0 - 1.0 / g


@njit
def torque_box(kind, radius, surfaces, wrap_angle, energizing, clamp_force, mu):
    """(lo, hi) torque limits of one element for a clamp force (N) and mu."""
    if clamp_force <= 0.0:
        return 0.0, 0.0
    if kind == KIND_BAND:
        strong, weak = band_factors(mu, wrap_angle)
        base = clamp_force * radius * surfaces
        if energizing > 0.0:
            return -base * weak, base * strong
        return -base * strong, base * weak
    cap = clamp_force * radius * surfaces * mu
    if kind == KIND_SPRAG_POSITIVE:
        return 0.0, cap
    if kind == KIND_SPRAG_NEGATIVE:
        return -cap, 0.0
    return -cap, cap


@njit
def clamp_force_for_capacity(kind, radius, surfaces, wrap_angle, capacity, mu):
    """Clamp force that gives ``capacity`` (N*m) in the element's strong direction."""
    if kind == KIND_BAND:
        strong, _ = band_factors(mu, wrap_angle)
        return capacity / (radius * surfaces * strong)
    return capacity / (radius * surfaces * mu)
