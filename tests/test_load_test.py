"""``dshaft.scenes.load_test``: the static axial load test of a shaft.

Checks: on a small shaft standing on its toe the load-settlement curve is linear
and its head stiffness is the bar's ``E A / L`` (the staircase's area) up to the
ends' share; a shaft with open cracks (broken bonds under tension) is softer and
one with a closed crack (broken bonds under compression) is not; a rod in soil
matches the 1-D closed form; a load above the crushing load is refused naming the
field, the value and the limit unless ``allow_crushing``; bad loads are refused
before anything runs.
"""

import math

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.scenes import piles
from dshaft.scenes.load_test import default_strength
from dshaft.scenes.pile_1d import SHAFT_SPRING, lysmer_toe
from dshaft.validation import reference
from dshaft.validation.structures import _lattice_area

CONCRETE = dshaft.Material(40e9, 0.2, 2400.0)
LOADS = [2e4, 4e4, 6e4]  # N: head stresses to 0.85 MPa on a 0.3 m shaft


def shaft(length=1.0, diameter=0.3):
    return dshaft.scenes.shaft_wave(length=length, diameter=diameter, spacing=0.05,
                                    concrete=CONCRETE, soil=[],
                                    hammer=dshaft.Hammer(pulse_width=2e-3))


def rod(n_segments=50, soil=True, toe="rock"):
    layers = [dshaft.SoilLayer(0.0, 10.0, 150.0, 1900.0, 0.3)] if soil else []
    return dshaft.scenes.pile_1d(length=10.0, diameter=0.6, n_segments=n_segments,
                                 concrete=CONCRETE, soil=layers, toe=toe,
                                 hammer=dshaft.Hammer(pulse_width=4e-3))


@pytest.fixture(scope="module")
def intact():
    scene = shaft()
    return scene, dshaft.scenes.load_test(scene, loads=LOADS, dtype="float64")


def cracked(scene, broken):
    return scene.with_state(scene.state._replace(bond_intact=~broken))


def test_linear_and_the_bars_stiffness(intact):
    scene, test = intact
    model = scene.config.model
    exact = reference.bar_head_stiffness(CONCRETE.youngs * _lattice_area(model),
                                         model.lattice_length)
    secant = test.loads / test.settlements
    assert test.converged.all() and test.kernel == "stencil/packed"
    assert np.ptp(secant) / test.stiffness < 1e-4
    # the held toe layer's lateral restraint stiffens by about 0.02 D/L (0.6 % here)
    assert test.stiffness / exact - 1 == pytest.approx(0.006, abs=0.004)
    summary = test.summary
    assert summary["stiffness"] == test.stiffness and summary["broken_bonds"] == 0
    assert summary["max_load"] == LOADS[-1]
    assert summary["crushing_load"] == pytest.approx(
        default_strength(CONCRETE.youngs) * math.pi * 0.3**2 / 4, rel=1e-12)


def test_open_cracks_soften_and_closed_ones_do_not(intact):
    scene, test = intact
    model = scene.config.model
    i, j = model.bond_i, model.bond_j
    r = np.hypot(model.x, model.y)
    # A cylindrical crack at half the radius over the top half: its bonds are
    # stretched by the section's Poisson expansion, so they open.
    ring = ((r[i] < 0.5 * model.radius) != (r[j] < 0.5 * model.radius)) & (
        model.bond_depth < 0.5 * model.length)
    soft = dshaft.scenes.load_test(cracked(scene, ring), loads=LOADS, dtype="float64")
    assert soft.kernel == "generic/flat" and soft.broken_bonds == ring.sum()
    assert soft.converged.all()
    assert soft.stiffness < 0.95 * test.stiffness
    assert np.all(soft.settlements > test.settlements)
    # A horizontal crack at mid-depth: every bond across it is compressed, so a
    # closed crack carries the load as the intact bonds did.
    across = (np.minimum(model.depth[i], model.depth[j]) < 0.5) & (
        np.maximum(model.depth[i], model.depth[j]) > 0.5)
    closed = dshaft.scenes.load_test(cracked(scene, across), loads=LOADS[:1],
                                     dtype="float64")
    assert closed.kernel == "generic/flat" and closed.broken_bonds == across.sum() > 0
    first = test.loads[0] / test.settlements[0]
    assert closed.stiffness == pytest.approx(first, rel=1e-7)


def test_rod_in_soil_matches_the_winkler_solution():
    pile = rod()
    test = dshaft.scenes.load_test(pile, max_load=1e5, steps=1, tol=1e-11,
                                   dtype="float64")
    layer = pile.params["soil"][0]
    ea = CONCRETE.youngs * math.pi * 0.3**2
    g = layer["density"] * layer["shear_wave_speed"] ** 2
    exact = reference.winkler_head_stiffness(ea, 10.0, SHAFT_SPRING * g,
                                             lysmer_toe(piles.ROCK, 0.3)[0])
    # the lumped rod's error falls as dz^2: 5.6e-5 at 50 segments
    assert test.stiffness == pytest.approx(exact, rel=2e-4)
    assert test.stiffness > reference.bar_head_stiffness(ea, 10.0)  # the soil helps


def test_crushing_load_is_refused_with_field_value_and_limit():
    scene = shaft()
    crushing = 30e6 * math.pi * 0.3**2 / 4
    with pytest.raises(InputError) as err:
        dshaft.scenes.load_test(scene, loads=[1e5, 3e6], compressive_strength=30e6)
    message = str(err.value)
    assert "loads[1]=3000000.0 N" in message and f"{crushing:.6g} N" in message
    assert "allow_crushing=True" in message and "3e+07 Pa" in message
    with pytest.raises(InputError, match=r"max_load=3000000.0 N exceeds"):
        dshaft.scenes.load_test(scene, max_load=3e6, compressive_strength=30e6)
    # a neck lowers the crushing load to its section
    necked = dshaft.scenes.shaft_wave(
        length=1.0, diameter=0.3, spacing=0.05, concrete=CONCRETE, soil=[],
        hammer=dshaft.Hammer(pulse_width=2e-3),
        defects=[dshaft.Defect("neck", top=0.3, thickness=0.3, area_ratio=0.5)])
    area = necked.config.model.concrete_area(necked.params)
    assert 0.4 < area / (math.pi * 0.3**2 / 4) < 0.6
    with pytest.raises(InputError, match="crushing load"):
        dshaft.scenes.load_test(necked, loads=[0.8 * crushing],
                                compressive_strength=30e6)


def test_allow_crushing_lets_the_load_through():
    pile = rod(n_segments=20, soil=False, toe="free")
    limit = 1e6 * math.pi * 0.3**2
    with pytest.raises(InputError, match="crushing"):
        dshaft.scenes.load_test(pile, loads=[2 * limit], compressive_strength=1e6)
    test = dshaft.scenes.load_test(pile, loads=[2 * limit], compressive_strength=1e6,
                                   allow_crushing=True, dtype="float64")
    assert test.crushing_load == pytest.approx(limit, rel=1e-12)
    assert test.loads[0] > test.crushing_load and test.converged.all()
    # a free rod on its held toe node: the bar's E A / L exactly
    ea = CONCRETE.youngs * math.pi * 0.3**2
    assert test.stiffness == pytest.approx(ea / 10.0, rel=1e-8)


@pytest.mark.parametrize("kwargs, match", [
    (dict(loads=[]), "non-empty"),
    (dict(loads=[[1e4, 2e4]]), "non-empty list"),
    (dict(loads="heavy"), "head loads"),
    (dict(loads=[1e4, -2e4]), r"loads\[1\]=-20000.0 must be a finite number > 0"),
    (dict(loads=[1e4, float("nan")]), r"loads\[1\]=nan"),
    (dict(loads=[2e4, 1e4]), r"loads\[1\]=10000.0 N must exceed loads\[0\]"),
    (dict(loads=[1e4], max_load=2e4), "not both"),
    (dict(), "give loads"),
    (dict(max_load=0.0), "max_load=0.0 must be a finite number > 0"),
    (dict(max_load=1e4, steps=0), "steps=0 must be an integer >= 1"),
    (dict(max_load=1e4, steps=2.5), "steps=2.5"),
    (dict(loads=[1e4, 2e4], linear_steps=3),
     r"linear_steps=3 must be an integer in \[1, 2\]"),
    (dict(loads=[1e4], compressive_strength=-1.0), "compressive_strength=-1.0"),
    (dict(loads=[1e4], method="newton"), "method='newton'"),
])
def test_bad_input_is_refused(kwargs, match):
    with pytest.raises(InputError, match=match):
        dshaft.scenes.load_test(shaft(), **kwargs)


def test_only_shaft_scenes():
    block = dshaft.scenes.fcc_block(cells=(2, 2, 2))
    with pytest.raises(InputError, match="needs a shaft scene.*'fcc_block'"):
        dshaft.scenes.load_test(block, loads=[1.0])
