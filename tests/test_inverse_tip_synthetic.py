"""``inverse.tip_synthetic``: anomaly geometry to radius arrays (areas against the
exact ones), the truths derived from it, the catalogue's composition and
determinism, and a short coarse record (noise, round trip, the physics' signs)."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from dshaft.errors import InputError
from dshaft.thermal.hydration import Mix, Soil
from inverse import load_tip
from inverse import tip_synthetic as ts

R = 0.6
SHAFT = ts.TipShaft("t", length=10.0, diameter=2 * R)


def _area_exact(shaft, depth):
    """pi R^2 (1 + the area changes of the bands holding ``depth``)."""
    change = sum(a.area_change for a in shaft.anomalies
                 if a.top <= depth <= a.top + a.thickness)
    return math.pi * R**2 * (1.0 + change)


# -- geometry --------------------------------------------------------------------


@pytest.mark.parametrize("half_width", [30.0, 60.0, 100.0, 165.0])
def test_window_mean_is_its_share(half_width):
    a = ts.Anomaly(2.0, 1.0, -0.05, angle=33.0, half_width=half_width)
    phi = np.linspace(0.0, 360.0, 72001)[:-1]
    w = a.window(phi)
    assert np.mean(w) == pytest.approx(half_width / 180.0, abs=1e-6)
    assert w.max() == 1.0 and w.min() == 0.0
    assert a.window([33.0])[0] == 1.0 and a.window([33.0 + 180.0])[0] == 0.0
    full = ts.Anomaly(2.0, 1.0, -0.05)
    assert np.all(full.window(phi) == 1.0) and full.local == -0.05


def test_coverage_sums_to_the_thickness():
    a = ts.Anomaly(2.013, 0.731, 0.1)
    layer = 0.046
    depth = layer * np.arange(300)
    c = a.coverage(depth, layer)
    assert c.sum() * layer == pytest.approx(0.731, rel=1e-12)
    assert set(np.unique(c[(c > 0) & (c < 1)]).round(9)).__len__() <= 2  # the edges


@pytest.mark.parametrize("anomaly", [
    ts.Anomaly(3.0, 1.0, -0.10),
    ts.Anomaly(3.0, 1.0, 0.15),
    ts.Anomaly(3.0, 1.0, -0.10, angle=70.0, half_width=60.0),
    ts.Anomaly(3.0, 1.0, 0.08, angle=200.0, half_width=90.0)])
def test_radius_array_has_the_anomalys_area(anomaly):
    shaft = dataclasses.replace(SHAFT, anomalies=(anomaly,))
    depth = np.array([1.0, 3.5, 6.0])  # outside, inside, outside
    fine = ts.sector_angles(1440)
    area = ts.section_area(ts.radius_array(shaft, depth, 1e-3, fine), fine)
    np.testing.assert_allclose(area, [_area_exact(shaft, z) for z in depth], rtol=1e-5)
    # the record's 24 sectors, linear in angle between them: the area is close
    coarse = ts.sector_angles(ts.SECTORS)
    area = ts.section_area(ts.radius_array(shaft, depth, 1e-3, coarse), coarse)
    np.testing.assert_allclose(area, [_area_exact(shaft, z) for z in depth], rtol=0.01)
    r = ts.radius_array(shaft, [3.5], 1e-3, coarse)[0]
    if anomaly.one_sided:  # the far side keeps the nominal radius
        far = round(((anomaly.angle + 180.0) % 360.0) / 15.0) % ts.SECTORS
        assert r[far] == pytest.approx(R)
        assert r.min() == pytest.approx(R * math.sqrt(1 + anomaly.local)) or (
            r.max() == pytest.approx(R * math.sqrt(1 + anomaly.local)))
    else:
        np.testing.assert_allclose(r, R * math.sqrt(1 + anomaly.area_change))


def test_section_area_of_a_circle_and_a_partial_layer():
    angles = ts.sector_angles(24)
    # a constant radius, linear in angle, is the circle itself
    assert ts.section_area(np.full((1, 24), R), angles)[0] == pytest.approx(
        math.pi * R**2, rel=1e-12)
    # two sectors' radii linear between them: the exact integral of r^2 / 2
    r = np.array([[0.5, 0.7, 0.5, 0.7]])
    phi = np.linspace(0.0, 0.5 * np.pi, 100001)
    quarter = 0.5 * np.trapezoid((0.5 + 0.2 * phi / (0.5 * np.pi)) ** 2, phi)
    assert ts.section_area(r, ts.sector_angles(4))[0] == pytest.approx(4 * quarter,
                                                                       rel=1e-8)
    shaft = dataclasses.replace(SHAFT, anomalies=(ts.Anomaly(1.0, 1.0, -0.2),))
    # a layer half inside the band gets half the change of area
    r = ts.radius_array(shaft, [1.0], 0.1, [0.0])[0, 0]
    assert r**2 == pytest.approx(R**2 * (1 - 0.1))


def test_truth_volume_and_cover():
    t = ts.truth(SHAFT)
    assert t["pour_volume"] == pytest.approx(math.pi * R**2 * 10.0, rel=1e-9)
    np.testing.assert_allclose(t["cover"], 0.075, atol=1e-12)
    neck = dataclasses.replace(SHAFT, anomalies=(ts.Anomaly(4.0, 1.2, -0.1),))
    t = ts.truth(neck)
    assert t["pour_volume"] == pytest.approx(math.pi * R**2 * (10.0 - 0.12), rel=1e-12)
    # the layers' sections hold that volume too (the last layer is above the toe)
    layered = np.trapezoid(math.pi * t["effective_radius"] ** 2, t["depth"])
    layered += math.pi * R**2 * (10.0 - t["depth"][-1])
    assert layered == pytest.approx(t["pour_volume"], rel=1e-3)
    inside = (t["depth"] > 4.1) & (t["depth"] < 5.1)
    np.testing.assert_allclose(t["effective_radius"][inside], R * math.sqrt(0.9),
                               rtol=1e-12)
    offset = dataclasses.replace(SHAFT, cage_offset=(0.03, -0.04), wires=8)
    points = offset.wire_points()
    np.testing.assert_allclose(ts.truth(offset)["cover"],
                               R - np.hypot(points[:, 0], points[:, 1]), atol=1e-12)
    assert ts.truth(offset)["cover"].min() == pytest.approx(0.075 - 0.05, abs=2e-3)


def test_shaft_checks_and_json_round_trip():
    with pytest.raises(InputError, match="cage_offset"):
        ts.TipShaft("x", cage_offset=(0.1, 0.0))
    with pytest.raises(InputError, match="angles has 3 angles for 4 wires"):
        ts.TipShaft("x", angles=(0.0, 90.0, 180.0))
    with pytest.raises(InputError, match="below the toe"):
        ts.TipShaft("x", anomalies=(ts.Anomaly(9.5, 1.0, -0.1),))
    with pytest.raises(InputError, match="area_change"):
        ts.Anomaly(1.0, 1.0, -0.3, angle=0.0, half_width=45.0)  # local -1.2
    with pytest.raises(InputError, match="half_width"):
        ts.Anomaly(1.0, 1.0, -0.1, half_width=90.0)
    shaft = ts.catalogue()[3]
    again = ts.TipShaft.from_dict(json.loads(json.dumps(shaft.as_dict())))
    assert again == shaft


# -- the catalogue ---------------------------------------------------------------


def _size(shaft):
    return max((abs(a.area_change) for a in shaft.anomalies), default=0.0)


def test_catalogue_composition():
    shafts = ts.catalogue()
    assert len(shafts) >= 24 and len({s.name for s in shafts}) == len(shafts)
    intact = [s for s in shafts if s.intact]
    assert len(intact) >= 6
    assert sum(math.hypot(*s.cage_offset) > 0 for s in intact) >= 3
    offsets = [math.hypot(*s.cage_offset) for s in shafts if any(s.cage_offset)]
    assert len(offsets) >= 6 and 0.025 - 1e-3 <= min(offsets)
    assert max(offsets) <= 0.075 + 1e-3
    assert {s.wires for s in shafts} == {4, 8}
    kinds = [(a.one_sided, a.area_change > 0) for s in shafts for a in s.anomalies]
    assert set(kinds) == {(False, False), (False, True), (True, False), (True, True)}
    sizes = sorted(_size(s) for s in shafts if not s.intact)
    assert sizes[0] < 0.03 and sizes[-1] > 0.15 and sizes[-1] <= 0.20
    for lo, hi in ts.NECK_BINS:  # each size bin of necks and inclusions: 4 and 8 wires
        wires = {s.wires for s in shafts for a in s.anomalies
                 if a.area_change < 0 and lo <= -a.area_change <= hi}
        assert wires == {4, 8}, (lo, hi)
    diameters = [s.diameter for s in shafts]
    assert diameters.count(1.2) > 0.75 * len(shafts) and {0.9, 1.5} <= set(diameters)
    for s in shafts:
        assert 12.0 <= s.time_h <= 30.0 and s.length == 10.0
        for a in s.anomalies:
            assert a.top >= ts.CLEARANCE and a.top + a.thickness <= 10.0 - ts.CLEARANCE
            assert a.local >= -ts.LOCAL_MIN - 1e-9
        assert s.mix != s.designed_mix
        p, d = s.mix.parameters(), s.designed_mix.parameters()
        assert abs(s.mix.binder / s.designed_mix.binder - 1) <= 0.05 + 1e-3
        for key in ("H_u", "tau", "beta"):
            assert 0.0 < abs(p[key] / d[key] - 1) <= ts.MIX_SPREAD[key] + 1e-3


def test_catalogue_is_deterministic():
    assert ts.catalogue(2026) == ts.catalogue(2026)
    assert ts.catalogue(2026) != ts.catalogue(7)


def test_prior_for():
    shaft = next(s for s in ts.catalogue() if s.anomalies)
    told = ts.prior_for(shaft, seed=3)
    assert told == ts.prior_for(shaft, seed=3)
    assert told["mix"] == shaft.designed_mix and told["cage"]["angles"] == shaft.wire_angles
    assert abs(told["soil"].temperature - shaft.soil.temperature) <= 1.0 + 1e-9
    assert abs(told["site"]["placement_temperature"]
               - shaft.placement_temperature) <= 1.0 + 1e-9
    volume = ts.truth(shaft)["pour_volume"]
    assert abs(told["pour_volume"] / volume - 1) <= 0.02
    assert json.dumps({k: v for k, v in told.items() if k not in ("mix", "soil")})


# -- records (a short coarse run) ------------------------------------------------

COARSE = {"spacing": 0.2, "sectors": 8}
SHORT = ts.TipShaft("short", length=3.0, diameter=0.9, cage_diameter=0.74,
                    soil=Soil(temperature=18.0), placement_temperature=26.0,
                    mix=Mix(binder=420.0), time_h=4.0)


def test_record_noise_and_layout():
    clean = ts.record(SHORT, noise=0.0, **COARSE)
    noisy = ts.record(SHORT, noise=0.1, seed=5, **COARSE)
    np.testing.assert_allclose(clean.depth, np.arange(0.0, 3.0 + 1e-9, ts.EVERY))
    assert clean.wires == ("wire_1", "wire_2", "wire_3", "wire_4")
    np.testing.assert_allclose(clean.times, [4.0 * 3600.0])
    assert clean.temperature.shape == (1, clean.depth.size, 4)
    residual = noisy.temperature - clean.temperature
    assert np.std(residual) == pytest.approx(0.1, rel=0.25)
    assert abs(np.mean(residual)) < 0.05
    assert np.array_equal(ts.record(SHORT, noise=0.1, seed=5, **COARSE).temperature,
                          noisy.temperature)
    # the concrete warms; the toe cools into the colder soil below it
    middle = clean.temperature[0, clean.depth.size // 2]
    assert np.all(middle > SHORT.placement_temperature)
    assert np.all(clean.temperature[0, -1] < middle - 1.0)


def test_record_round_trip_through_csv(tmp_path):
    rec = ts.record(SHORT, noise=0.1, seed=1, **COARSE)
    path = ts.write_tip_csv(rec, tmp_path / "short.csv", comment="synthetic")
    ts.write_truth(path, SHORT, **COARSE, seed=1)
    back = load_tip(path)
    np.testing.assert_allclose(back.temperature, rec.temperature, atol=5e-5)
    np.testing.assert_allclose(back.times, rec.times)
    assert back.noise == pytest.approx(rec.noise, rel=0.01)
    shaft, rest = ts.read_truth(path)
    assert shaft == SHORT and rest["made_by"]["seed"] == 1
    assert rest["truth"]["pour_volume"] == pytest.approx(math.pi * 0.45**2 * 3.0)


def test_neck_reads_cold():
    neck = dataclasses.replace(SHORT, anomalies=(ts.Anomaly(1.2, 0.8, -0.25),))
    intact = ts.record(SHORT, noise=0.0, **COARSE)
    base, depth = intact.temperature[0], intact.depth
    cold = ts.record(neck, noise=0.0, **COARSE).temperature[0]
    inside = (depth > 1.3) & (depth < 1.9)
    assert np.all(cold[inside] < base[inside] - 0.1)
    # the neck's effect fades with the distance from it
    far = np.abs(depth - 1.6) > 1.0
    assert np.max(np.abs(cold[far] - base[far])) < np.min(base[inside] - cold[inside])


@pytest.mark.slow
def test_an_off_centre_cage_reads_warm_and_cold():
    intact = ts.record(SHORT, noise=0.0, **COARSE)
    base, depth = intact.temperature[0], intact.depth
    shifted = dataclasses.replace(SHORT, cage_offset=(0.05, 0.0))
    t = ts.record(shifted, noise=0.0, **COARSE).temperature[0]
    core = (depth > 0.8) & (depth < 2.2)
    # wire 1 (0 deg) is pushed towards the surface, wire 3 (180 deg) to the axis
    assert np.all(t[core, 0] < base[core, 0]) and np.all(t[core, 2] > base[core, 2])


@pytest.mark.parametrize("name", sorted(ts.EXAMPLES))
def test_shipped_examples_match_their_shafts(name):
    path = Path(__file__).parents[1] / "examples" / "records" / f"{name}.csv"
    record = load_tip(path)
    shaft, rest = ts.read_truth(path)
    assert shaft == ts.EXAMPLES[name]
    assert record.temperature.shape == (1, 34, shaft.wires)
    np.testing.assert_allclose(record.times, [shaft.time_h * 3600.0])
    assert rest["made_by"]["spacing"] == ts.SPACING and rest["made_by"]["noise"] == 0.1
    assert 0.07 < record.noise < 0.13  # 0.1 C of noise, estimated
    np.testing.assert_allclose(rest["truth"]["cover"], ts.truth(shaft)["cover"])
