"""``dshaft.validation.structures``: the thermal-stress cylinder and the load test's
cases, and the closed forms they compare against."""

import math

import numpy as np
import pytest
from scipy import integrate

from dshaft.validation import reference, registry, structures


def test_cases_are_registered():
    names = {n for p in registry.CORE for n in p.names}
    assert {"load_test_elastic", "load_test_elastic_bar", "load_test_elastic_winkler",
            "thermal_stress_cylinder_surface", "thermal_stress_cylinder_centre",
            "thermal_stress_cylinder_radial"} <= names


def test_cylinder_solution_is_the_thermoelastic_one():
    radius, modulus, rise = 0.7, 3.0e5, 20.0
    hoop, radial = reference.cylinder_thermal_stress(np.array([0.0, radius]), radius,
                                                     modulus, rise)
    assert hoop[1] == pytest.approx(modulus * rise / 2) and radial[1] == 0.0
    assert hoop[0] == radial[0] == pytest.approx(-modulus * rise / 4)

    # From the general solution, integrals of T done numerically.
    def temperature(r):
        return rise * (1.0 - r**2 / radius**2)

    def moment(r):
        return integrate.quad(lambda s: temperature(s) * s, 0.0, r)[0]

    for r in (0.1, 0.35, 0.6):
        outer = moment(radius) / radius**2
        h, q = reference.cylinder_thermal_stress(r, radius, modulus, rise)
        assert h == pytest.approx(modulus * (outer + moment(r) / r**2 - temperature(r)))
        assert q == pytest.approx(modulus * (outer - moment(r) / r**2))
    # A free section carries no net hoop force across a diameter.
    net = integrate.quad(
        lambda r: reference.cylinder_thermal_stress(r, radius, modulus, rise)[0],
        0.0, radius)[0]
    assert abs(net) < 1e-9 * modulus * rise * radius


def test_winkler_limits():
    ea, length = 1.1e10, 10.0
    # no shaft springs: the bar in series with its toe spring
    toe = 3e9
    assert reference.winkler_head_stiffness(ea, length, 1e-6, toe) == pytest.approx(
        1.0 / (length / ea + 1.0 / toe), rel=1e-9)
    # a rigid toe: E A lambda coth(lambda L)
    ks = 2e8
    lam = math.sqrt(ks / ea)
    assert reference.winkler_head_stiffness(ea, length, ks, 1e30) == pytest.approx(
        ea * lam / math.tanh(lam * length), rel=1e-12)


def test_thermal_stress_cylinder_fast_variant_passes():
    cases = structures.thermal_cylinder_cases(True, None, "float64")
    assert [c.name for c in cases] == list(structures.PRODUCERS[1].names)
    for case in cases:
        assert case.passed, case
    surface, centre, radial = cases
    # tension at the surface, compression at the centre
    assert surface.value > 0 > centre.value and radial.value < 0


@pytest.mark.slow
def test_load_test_elastic_fast_variant_passes():
    for case in structures.load_test_cases(True, None, "float64"):
        assert case.passed, case
