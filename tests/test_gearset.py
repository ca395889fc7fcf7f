"""The coupled planetary sets: matrices derived from Table 4.2 against the seed's closed forms."""
import copy
import dataclasses

import numpy as np
import pytest

from hm440_sim.config import ConfigError, ParamTree, load_params
from hm440_sim.gearset import GearsetParams, build_gearset
from hm440_sim.powertrain import Powertrain

SEED_RATIOS = {"1": 2.921, "2": 1.568, "3": 1.000, "4": 0.705, "R": -2.385, "sun1_per_turbine_2nd": 1.863}


@pytest.fixture(scope="module")
def gp():
    return GearsetParams.from_config(load_params().section("gearset"))


def seed_coefficients(p: GearsetParams):
    """A_1..A_6 (after 4.43) and B_11, B_12, B_22 (after 4.64), typed from the seed."""
    r = p.radius
    A2 = r["ring1"] / r["sun1"]
    A1 = 1 + A2
    A3 = r["ring1"] / r["pinion1"]
    A5 = r["ring2"] / r["sun2"]
    A4 = 1 + A5
    A6 = r["ring2"] / r["pinion2"]
    n1, n2 = p.count_pinion1, p.count_pinion2
    B11 = (A2 ** 2 * p.inertia_sun1 + n1 * A3 ** 2 * p.inertia_pinion1 + p.inertia_carrier2_ring1
           + A4 ** 2 * p.inertia_sun2
           + n2 * (A6 ** 2 * p.inertia_pinion2 + p.mass_pinion2 * (r["sun2"] + r["pinion2"]) ** 2))
    B12 = (-A1 * A2 * p.inertia_sun1 - n1 * A3 ** 2 * p.inertia_pinion1 - A4 * A5 * p.inertia_sun2
           - n2 * A6 ** 2 * p.inertia_pinion2)
    B22 = (A1 ** 2 * p.inertia_sun1 + n2 * A6 ** 2 * p.inertia_pinion2 + p.inertia_carrier1_ring2
           + A5 ** 2 * p.inertia_sun2
           + n1 * (A3 ** 2 * p.inertia_pinion1 + p.mass_pinion1 * (r["sun1"] + r["pinion1"]) ** 2))
    return (A1, A2, A3, A4, A5, A6), np.array([[B11, B12], [B12, B22]])


def test_ratios_from_tooth_counts(plant):
    ratios = plant.ratios()
    for key, seed in SEED_RATIOS.items():
        assert ratios[key] == pytest.approx(seed, rel=1e-3), key


def test_kinematic_matrix_matches_seed_closed_form(gp):
    (A1, A2, A3, A4, A5, A6), _ = seed_coefficients(gp)
    C = build_gearset(gp).C_G
    # (4.40)-(4.43): alpha1 = A1 th2 - A2 th1, gamma1 = A3 (th1 - th2), alpha2 = A4 th1 - A5 th2,
    # gamma2 = A6 (th2 - th1); columns are (th1, th2)
    expected = np.array([[-A2, A1], [A3, -A3], [A4, -A5], [-A6, A6]])
    np.testing.assert_allclose(C, expected, rtol=2e-4)   # radii vs teeth, Table 4.2 rounding


def test_mass_matrix_matches_seed_without_pinion_spin(gp):
    """With pinion spin inertia zeroed, our derivation and the seed's B_ij agree exactly."""
    p = dataclasses.replace(gp, inertia_pinion1=0.0, inertia_pinion2=0.0)
    _, seed_E = seed_coefficients(p)
    np.testing.assert_allclose(build_gearset(p).E_G, seed_E, rtol=3e-4)


def test_absolute_pinion_spin_changes_mass_matrix_by_under_one_percent(gp):
    _, seed_E = seed_coefficients(gp)
    E = build_gearset(gp).E_G
    rel = np.abs(E - seed_E) / np.abs(seed_E)
    assert np.all(rel < 1e-2)
    assert np.all(rel > 1e-3)     # 0.3-0.6 %: the pinions' carrier rotation, n I_P A_3 and n I_P A_6


def test_virtual_work_input_matrix_and_D(gp):
    (A1, A2, A3, A4, A5, A6), _ = seed_coefficients(gp)
    g = build_gearset(gp)
    # (4.57): Q_th1 = -A2 T_S1 + T_C2R1 + A4 T_S2, Q_th2 = A1 T_S1 + T_C1R2 - A5 T_S2
    expected_B = np.array([[-A2, 0.0, A4, 1.0], [A1, 1.0, -A5, 0.0]])
    np.testing.assert_allclose(g.B_G, expected_B, rtol=2e-4)
    # D (4.123): first two rows E^-1 B, the last two the sun accelerations H E^-1 B
    np.testing.assert_allclose(g.D[:2], np.linalg.solve(g.E_G, g.B_G))
    np.testing.assert_allclose(g.D[2:], g.H_G @ g.D[:2])


def test_mass_matrix_is_symmetric_positive_definite(gp):
    E = build_gearset(gp).E_G
    np.testing.assert_allclose(E, E.T)
    assert np.all(np.linalg.eigvalsh(E) > 0)


def test_inconsistent_radius_is_rejected_with_the_field_named():
    params = load_params()
    raw = copy.deepcopy(dict(params.raw))
    raw["gearset"] = dict(raw["gearset"])
    raw["gearset"]["radius_ring1"] = {"value": 0.05, "unit": "m", "source": "test"}
    with pytest.raises(ConfigError) as err:
        Powertrain(ParamTree("bad.yaml", raw))
    assert "gearset.radius_ring1" in str(err.value) and "bad.yaml" in str(err.value)
