"""Thermal materials: the mix regressions, the hydration laws, the parameter schema
and the checks on Mix and Soil input."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import params as schema
from dshaft.errors import InputError
from dshaft.scenes.thermal import adiabatic_block, periodic_block
from dshaft.thermal import Mix, Soil, from_table, hydration, materials
from dshaft.validation import reference


def test_mix_regressions_match_the_typical_cement():
    mix = Mix(w_cm=0.45)
    p = mix.parameters()
    assert hydration.cement_heat(mix) / 1000 == pytest.approx(480.7, abs=0.05)
    assert p["tau"] / 3600 == pytest.approx(15.06, abs=0.005)
    assert p["beta"] == pytest.approx(0.645, abs=0.0005)
    assert p["alpha_u"] == pytest.approx(0.720, abs=0.0005)
    assert 40e3 < p["E"] < 47e3
    assert Mix(w_cm=0.45, tau=3600.0).parameters()["tau"] == 3600.0  # override


def test_references_reproduce_physics_sheet():
    t, temp = reference.adiabatic_time_at_age()
    assert t / 3600 == pytest.approx(11.789, abs=5e-4)
    assert temp == pytest.approx(48.470, abs=5e-4)
    assert reference.slab_temperature(1.0, 86400) == pytest.approx(35.8909, abs=1e-4)
    assert reference.slab_temperature(1.0, 7 * 86400) == pytest.approx(175.6015,
                                                                        abs=1e-4)
    assert reference.slab_temperature(0.5, 86400) == pytest.approx(33.4049, abs=1e-4)


def test_degree_of_hydration_law_and_its_gradient_at_zero_age():
    alpha_u, tau, beta = 0.75, 15 * 3600.0, 0.75

    def alpha(t):
        return hydration.degree_of_hydration(t, alpha_u, tau, beta)

    assert float(alpha(jnp.asarray(0.0))) == 0.0
    assert float(alpha(jnp.asarray(tau))) == pytest.approx(alpha_u * math.exp(-1.0),
                                                           rel=1e-14)
    ages = jnp.linspace(0.0, 10 * tau, 50)
    assert np.all(np.diff(np.asarray(alpha(ages))) > 0)
    grad = jax.grad(alpha)(jnp.asarray(0.0))
    assert np.isfinite(float(grad)) and float(grad) == 0.0  # double-where at t_e = 0
    # d alpha/dt_e = alpha beta (tau/t)^beta / t, against the closed form
    t = 2 * tau
    closed = float(alpha(t)) * beta * (tau / t) ** beta / t
    assert float(jax.grad(alpha)(jnp.asarray(t))) == pytest.approx(closed, rel=1e-12)


def test_arrhenius_age_rate_and_material_laws():
    assert float(hydration.age_rate(21.0, 40e3, 21.0)) == pytest.approx(1.0, rel=1e-15)
    rate = float(hydration.age_rate(40.0, 40e3, 20.0))
    expected = math.exp(40e3 / 8.314 * (1 / 293.15 - 1 / 313.15))
    assert rate == pytest.approx(expected, rel=1e-12)
    assert float(hydration.conductivity_factor(0.0)) == pytest.approx(1.33)
    assert float(hydration.conductivity_factor(1.0)) == pytest.approx(1.0)
    masses = {"cement": 400.0, "water": 168.0, "aggregate": 1832.0}
    rc = float(hydration.van_breugel_rho_c(0.5, 30.0, masses, 1140.0, 800.0, 4184.0))
    c_ef = 8.4 * 30.0 + 339.0
    by_hand = 400 * 0.5 * c_ef + 400 * 0.5 * 1140 + 1832 * 800 + 168 * 4184
    assert rc == pytest.approx(by_hand, rel=1e-14)


def test_every_thermal_parameter_is_declared_with_its_unit():
    declared = schema.schema("thermal")
    shaft = dshaft.scenes.drilled_shaft(spacing=0.4)
    # The shaft uses every term; its params are exactly the schema's names.
    assert list(shaft.params) == list(declared)
    scenes = [shaft, dshaft.scenes.thermal_slab(spacing=0.2),
              dshaft.scenes.thermal_cylinder(spacing=0.2),
              adiabatic_block(Mix()), periodic_block(2, 0.1, 2.0, 2.4e6)]
    for scene in scenes:
        for name in scene.params:
            assert name in declared, (scene.config.builder, name)
            assert schema.unit(name), name
    assert schema.unit("k_u") == "W/(m K)"
    assert schema.unit("air_temperature") == "degC"
    assert schema.unit("tau") == "s" and schema.unit("E") == "J/mol"
    # Defaults are those of Mix() and Soil().
    assert declared["H_u"].default == Mix().parameters()["H_u"]
    assert declared["soil_k"].default == Soil().conductivity
    slab = dshaft.scenes.thermal_slab(spacing=0.2)
    assert set(slab.params) == {p.name for t in ("conduction", "generation",
                                                 "convection")
                                for p in materials.TERMS[t]}
    with pytest.raises(KeyError, match="no thermal parameter"):
        materials.scene_params(["conduction"], soil_k=1.0)


def test_bad_mix_and_soil_input_is_refused():
    with pytest.raises(InputError, match="conductivity"):
        Soil(conductivity=-1.0)
    with pytest.raises(InputError, match="conductivity"):
        dshaft.scenes.thermal_slab(conductivity=-2.0)
    with pytest.raises(InputError, match=r"h_conv=-1.0 must be .* W/\(m\^2 K\)"):
        dshaft.scenes.thermal_cylinder(h_conv=-1.0)
    with pytest.raises(InputError, match="w_cm"):
        Mix(w_cm=0.9)
    with pytest.raises(InputError, match="must not exceed 1"):
        Mix(c3s=0.7, c2s=0.3)
    with pytest.raises(InputError, match="fly_ash"):
        Mix(fly_ash=0.6, slag=0.5)
    with pytest.raises(InputError, match="binder"):
        from_table("Mix", {"bindr": 400.0}, where="[scene.mix]")


def test_unknown_mix_and_soil_keywords_suggest_the_closest_name():
    with pytest.raises(InputError, match="did you mean 'binder'"):
        Mix(bindr=400.0)
    with pytest.raises(InputError, match="did you mean 'conductivity'"):
        Soil(conductivty=1.5)
