"""``inverse.synthetic``: the blows' shape, noise and seeds, the truth's physics
(first pulse and toe echo of a free rod), the benchmark catalogue's coverage and
validity, ``prior_for``, and the CSV / truth files read back by ``load_record``."""

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from inverse import records, synthetic
from inverse.prior import ShaftPrior

SOIL = (dshaft.SoilLayer(0.0, 2.0, 150.0), dshaft.SoilLayer(2.0, 9.0, 300.0))
SHAFT = synthetic.Shaft("short", 4.0, 0.4, 4000.0, soil=SOIL, pulse_width=0.5e-3)
FREE = dataclasses.replace(SHAFT, name="free", soil=(), toe="free")
FAST = {"resolution": 0.05}  # 80 segments, 40 per pulse length
RECORDS = Path(__file__).resolve().parents[1] / "examples" / "records"


def test_blows_are_sampled_from_zero_for_the_default_duration():
    times, v, force = synthetic.blows(SHAFT, **FAST)
    duration = 2.5 * 2 * 4.0 / 4000.0 + 2 * 0.5e-3
    assert synthetic.default_duration(SHAFT) == pytest.approx(duration)
    assert times[0] == 0.0 and np.allclose(np.diff(times), 1 / 50e3)
    assert times[-1] == pytest.approx(duration, abs=1 / 50e3)
    assert v.shape == (times.size, 4) and force.shape == (times.size,)
    assert force.max() == pytest.approx(synthetic.PEAK_FORCE, rel=0.05)
    times, v, _ = synthetic.blows(SHAFT, n_blows=2, sampling_rate=20e3,
                                  duration=3e-3, **FAST)
    assert v.shape == (61, 2) and times[-1] == pytest.approx(3e-3)


def test_the_noise_is_the_asked_fraction_of_the_peak_and_coloured_as_asked():
    _, clean, _ = synthetic.blows(SHAFT, noise=0.0, seed=5, **FAST)
    peak = np.abs(clean).max()
    phi = math.exp(-1 / (50e3 * synthetic.CORRELATION_FRACTION * 0.5e-3))
    for colour, lag_one in ((0.0, 0.0), (0.5, 0.5 * phi), (1.0, phi)):
        _, v, _ = synthetic.blows(SHAFT, noise=0.02, colour=colour, seed=5, **FAST)
        scatter = v - clean
        assert scatter.std() / (0.02 * peak) == pytest.approx(1.0, abs=0.2)
        r1 = np.mean([np.corrcoef(s[:-1], s[1:])[0, 1] for s in scatter.T])
        assert r1 == pytest.approx(lag_one, abs=0.1)


def test_blows_differ_in_amplitude_by_up_to_five_percent_not_in_shape():
    _, clean, _ = synthetic.blows(SHAFT, n_blows=8, noise=0.0, **FAST)
    peak = np.argmax(np.abs(clean[:, 0]))
    assert np.allclose(clean, clean[:, :1] * clean[peak] / clean[peak, 0], rtol=1e-12,
                       atol=1e-15)
    gain = clean[peak] / clean[peak].mean()
    assert np.all(np.abs(gain - 1) <= 0.1) and gain.std() > 0.005


def test_seeds_reproduce_the_blows_and_change_them():
    a = synthetic.blows(SHAFT, seed=3, **FAST)[1]
    assert np.array_equal(a, synthetic.blows(SHAFT, seed=3, **FAST)[1])
    assert not np.allclose(a, synthetic.blows(SHAFT, seed=4, **FAST)[1])


def test_a_free_rods_head_moves_down_at_F_over_Z_and_echoes_at_2L_over_c():
    times, v, force = synthetic.blows(FREE, n_blows=1, noise=0.0, **FAST)
    v = v[:, 0]
    impedance = 2400.0 * 4000.0 * math.pi * 0.2**2
    first = times < 2 * 4.0 / 4000.0
    assert v[first].max() == pytest.approx(force.max() / impedance, rel=0.02)
    # the free head doubles the free toe's echo, of the input's sign
    echo = ~first & (times < 4 * 4.0 / 4000.0)
    assert v[echo].max() == pytest.approx(2 * v[first].max(), rel=0.05)
    delay = times[echo][np.argmax(v[echo])] - times[first][np.argmax(v[first])]
    assert delay == pytest.approx(2 * 4.0 / 4000.0, abs=2 / 50e3)


def test_record_averages_the_blows_and_names_its_source():
    rec = synthetic.record(SHAFT, seed=1, **FAST)
    _, v, force = synthetic.blows(SHAFT, seed=1, **FAST)
    assert isinstance(rec, records.Record) and rec.blows == 4
    assert np.allclose(rec.velocity[:, 0], v.mean(axis=1))
    assert np.allclose(rec.force, force) and rec.sensor_radius is None
    assert rec.source.startswith("synthetic: short (1d, dz=0.05 m)")


@pytest.mark.filterwarnings("ignore:soil")  # coarse: 1.5-3 points per shear wave
def test_a_3d_scene_strikes_the_centre_and_senses_at_the_radius_asked():
    scene = synthetic.scene(SHAFT, "3d", resolution=0.05, sensor_radius=0.1)
    model = scene.config.model
    node = model.sensor_nodes[0]
    assert math.hypot(model.x[node], model.y[node]) == pytest.approx(0.1, abs=0.05)
    assert model.spacing == 0.05 and model.hammer_nodes >= 1


@pytest.mark.slow
def test_a_3d_record_has_a_positive_first_pulse_and_its_sensor_radius():
    """A 55k-node lattice for 6 ms: about 20 s on two cores."""
    tiny = dataclasses.replace(SHAFT, length=2.0)
    with pytest.warns(UserWarning, match="shear wavelength"):
        rec = synthetic.record(tiny, model="3d", resolution=0.05)
    assert rec.sensor_radius[0] == pytest.approx(0.1, abs=0.05)
    first = rec.times < 2 * 2.0 / 4000.0
    impedance = 2400.0 * 4000.0 * math.pi * 0.2**2
    assert rec.velocity[first, 0].max() == pytest.approx(1e3 / impedance, rel=0.3)


@pytest.mark.parametrize("options", [
    {"n_blows": 0}, {"noise": -0.1}, {"colour": 1.5}, {"model": "2d"},
    {"sampling_rate": 0.0}, {"duration": -1.0}, {"resolution": 0.0}])
def test_blows_reject_bad_arguments(options):
    with pytest.raises(InputError):
        synthetic.blows(SHAFT, **options)


def test_a_shaft_rejects_bad_truths():
    with pytest.raises(InputError, match="toe"):
        dataclasses.replace(SHAFT, toe="sand")
    with pytest.raises(InputError, match="top"):
        dataclasses.replace(SHAFT, soil=(dshaft.SoilLayer(1.0, 9.0, 200.0),))
    with pytest.raises(InputError, match="outside the shaft"):
        dataclasses.replace(SHAFT, defects=(dshaft.Defect("neck", 3.5, 1.0, 0.8),))
    assert SHAFT.intact and not dataclasses.replace(
        SHAFT, defects=(dshaft.Defect("neck", 1.0, 0.5, 0.8),)).intact


# --- the catalogue ----------------------------------------------------------------


@pytest.fixture(scope="module")
def catalogue():
    return synthetic.catalogue()


def test_the_catalogue_is_seeded_and_blind(catalogue):
    assert catalogue == synthetic.catalogue(2026)
    assert catalogue != synthetic.catalogue(7)
    names = [s.name for s in catalogue]
    assert len(catalogue) >= 48 and len(set(names)) == len(names)
    assert all(n.startswith("S") and n[1:].isdigit() for n in names)
    counts = [len(s.defects) for s in catalogue]
    assert 8 <= counts.count(0) <= 12 and counts.count(2) >= 8
    kinds = {d.kind for s in catalogue for d in s.defects}
    assert kinds == {"neck", "bulge", "inclusion", "soft_toe"}


def test_the_catalogue_covers_every_area_and_depth_bin(catalogue):
    cells = [synthetic.defect_bins(d, s.diameter)
             for s in catalogue for d in s.defects]
    for a, z in itertools.product(range(3), range(3)):
        assert cells.count((a, z)) >= 2
    singles = [synthetic.defect_bins(s.defects[0], s.diameter)
               for s in catalogue if len(s.defects) == 1]
    assert {a for a, _ in singles} == {0, 1, 2} and {z for _, z in singles} == {0, 1, 2}


def test_the_catalogues_shafts_lie_in_the_benchmarks_ranges(catalogue):
    for s in catalogue:
        assert 10 <= s.length / s.diameter <= 30 and 6 <= s.length <= 30
        assert 0.45 <= s.diameter <= 1.5 and 3600 <= s.wave_speed <= 4400
        assert s.pulse_width >= 0.4e-3
        assert s.wave_speed * s.pulse_width / s.diameter >= 4.0 - 1e-9
        assert 1 <= len(s.soil) <= 3 and s.toe in ("soil", "rock")
        assert all(120 <= layer.shear_wave_speed <= 400 for layer in s.soil)
        assert s.soil[-1].bottom > s.length


def test_the_catalogues_defects_are_placed_as_promised(catalogue):
    for s in catalogue:
        for d in s.defects:
            assert d.top >= 1.0 and 0.2 <= d.thickness <= 2.0
            assert 0.05 <= abs(1 - d.area_ratio) <= 0.45
            assert (d.angle is not None) == (d.kind == "inclusion")
            bottom = d.top + d.thickness
            if d.kind == "soft_toe":
                assert bottom == pytest.approx(s.length)
            else:
                assert bottom <= s.length - 1.0 + 1e-9
        for a, b in zip(s.defects, s.defects[1:]):
            assert b.top - (a.top + a.thickness) >= 1.0 - 1e-9


def test_every_catalogue_shaft_builds_its_1d_truth(catalogue):
    for s in catalogue:
        scene = synthetic.scene(s)
        assert scene.config.model.segment <= synthetic.SEGMENT + 1e-12


# --- prior_for ------------------------------------------------------------------------


def test_prior_for_holds_the_truth_and_perturbs_the_soil(catalogue):
    for s in catalogue[:12]:
        values = synthetic.prior_for(s, seed=1)
        prior = ShaftPrior(**values)
        lo, hi = prior.wave_speed_range
        assert lo <= s.wave_speed <= hi and prior.wave_speed == 4000.0
        assert prior.length_range[0] <= s.length <= prior.length_range[1]
        assert prior.diameter == s.diameter and prior.toe == s.toe
        ratio = np.array([p.shear_wave_speed / t.shear_wave_speed
                          for p, t in zip(prior.soil, s.soil)])
        assert np.all(np.abs(ratio - 1) <= 0.25 + 1e-3) and np.any(ratio != 1)
        assert synthetic.prior_for(s, seed=1) == values
    with pytest.raises(InputError, match="wave_speed"):
        synthetic.prior_for(dataclasses.replace(SHAFT, wave_speed=4600.0), seed=0)


# --- files ----------------------------------------------------------------------------


def test_write_csv_reads_back_through_load_record(tmp_path):
    times, v, force = synthetic.blows(SHAFT, seed=2, **FAST)
    path = synthetic.write_csv(tmp_path / "short.csv", times, v, force,
                               comment="made by dshaft pile_1d\n4 blows")
    text = path.read_text().splitlines()
    assert text[:2] == ["# made by dshaft pile_1d", "# 4 blows"]
    assert text[2] == "time_s,velocity_m_s_1,velocity_m_s_2,velocity_m_s_3," \
                      "velocity_m_s_4,force_N"
    rec = records.load_record(path)
    assert rec.blows == 4 and np.allclose(rec.times, times, rtol=1e-7)
    peak = np.abs(v).max()
    assert np.abs(rec.velocity[:, 0] - v.mean(axis=1)).max() < 1e-6 * peak
    assert np.allclose(rec.force, force, rtol=1e-5, atol=1e-6)
    radius = synthetic.write_csv(tmp_path / "r.csv", times, v[:, 0], sensor_radius=0.1)
    assert records.load_record(radius).sensor_radius[0] == pytest.approx(0.1)


def test_the_truth_sidecar_round_trips(tmp_path, catalogue):
    shaft = next(s for s in catalogue if any(d.kind == "inclusion" for d in s.defects))
    sidecar = synthetic.write_truth(tmp_path / "x.csv", shaft, noise=0.02)
    assert sidecar.name == "x.truth.json"
    assert synthetic.read_truth(tmp_path / "x.csv") == (shaft, {"noise": 0.02})


@pytest.mark.parametrize("name", ["intact_15m", "neck_15m", "two_defects_18m"])
def test_the_shipped_records_load_and_keep_their_truth_aside(name):
    path = RECORDS / f"{name}.csv"
    rec = records.load_record(path)
    shaft, made_by = synthetic.read_truth(path)
    assert rec.blows == 4 and rec.sampling_rate == pytest.approx(50e3)
    assert rec.duration >= 2 * shaft.length / shaft.wave_speed
    assert path.stat().st_size < 300e3 and made_by["segment_m"] == 0.02
    comments = [line for line in path.read_text().splitlines() if line.startswith("#")]
    assert not any("area_ratio" in c or "wave_speed" in c for c in comments)
