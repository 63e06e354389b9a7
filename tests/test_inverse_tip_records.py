"""``inverse.tip_records``: the TIP CSV round trip, units, missing readings, the
noise estimator against known noise, every bad-file error, and a dshaft result
file of a short coarse ``drilled_shaft`` run."""

import math

import h5py
import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.scenes.thermal import drilled_shaft, thermal_slab
from dshaft.thermal.hydration import Soil
from dshaft.thermal.run import cage_probes
from inverse import TipRecord, load_tip
from inverse.tip_records import NOISE_FLOOR, estimate_noise, write_tip_csv

DEPTHS = np.round(np.arange(0.0, 10.01, 0.3), 4)  # m, a sensor every 0.3 m


def _profile(depth, wire=0, time_h=24.0, length=10.0, diameter=1.2):
    """A TIP-like profile, degC: a warm core falling off over about a diameter
    towards the head and the toe, a little warmer on wire 0, warming with time."""
    core = 20.0 + 0.9 * time_h + 0.3 * wire
    roll = (np.tanh((depth + 0.1) / (0.6 * diameter))
            * np.tanh((length + 0.1 - depth) / (0.6 * diameter)))
    return 18.0 + (core - 18.0) * roll


def _write(tmp_path, header, rows, comments=(), name="tip.csv"):
    lines = [*comments, ",".join(header)]
    lines += [",".join(str(c) for c in row) for row in rows]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _rows(depth=DEPTHS, wires=4, times=None, depth_scale=1.0, to_f=False,
          hours_per_unit=1.0):
    """Data rows: the times in the file's unit (``hours_per_unit`` h each), the
    depths in m / ``depth_scale``, the profile in degC (or degF)."""
    rows = []
    for t in (None,) if times is None else times:
        hours = 24.0 if t is None else t * hours_per_unit
        for z in depth:
            temps = [_profile(z, j, hours) for j in range(wires)]
            temps = [32.0 + 9.0 / 5.0 * v for v in temps] if to_f else temps
            rows.append(([] if t is None else [f"{t:g}"]) + [f"{z / depth_scale:.6f}"]
                        + [f"{v:.4f}" for v in temps])
    return rows


def _header(wires=4, time=None, depth="depth_m", unit="C"):
    return ([time] if time else []) + [depth] + [f"wire_{j + 1}_{unit}"
                                                  for j in range(wires)]


# -- round trips and units -------------------------------------------------------


def test_one_time_round_trip(tmp_path):
    path = _write(tmp_path, _header(), _rows(), comments=["# logger export"])
    record = load_tip(path, noise=0.1)
    assert record.wires == ("wire_1", "wire_2", "wire_3", "wire_4")
    assert record.times is None and record.temperature.shape == (1, DEPTHS.size, 4)
    np.testing.assert_allclose(record.depth, DEPTHS, atol=1e-9)
    expected = np.stack([_profile(DEPTHS, j) for j in range(4)], axis=1)
    np.testing.assert_allclose(record.temperature[0], expected, atol=6e-5)
    assert record.noise == 0.1 and record.source == str(path)
    again = load_tip(write_tip_csv(record, tmp_path / "again.csv"), noise=0.1)
    np.testing.assert_allclose(again.temperature, record.temperature, atol=1e-4)
    np.testing.assert_allclose(again.depth, record.depth, atol=1e-4)
    assert again.times is None and again.wires == record.wires


def test_several_times_round_trip(tmp_path):
    times_h = [12.0, 18.0, 24.0]
    path = _write(tmp_path, _header(time="time_h"), _rows(times=times_h))
    record = load_tip(path)
    np.testing.assert_allclose(record.times, np.array(times_h) * 3600.0)
    assert record.temperature.shape == (3, DEPTHS.size, 4)
    for k, t in enumerate(times_h):
        np.testing.assert_allclose(record.temperature[k, :, 2],
                                   _profile(DEPTHS, 2, t), atol=6e-5)
    again = load_tip(write_tip_csv(record, tmp_path / "again.csv"))
    np.testing.assert_allclose(again.times, record.times)
    np.testing.assert_allclose(again.temperature, record.temperature, atol=1e-4)


def test_feet_fahrenheit_and_minutes(tmp_path):
    path = _write(tmp_path, _header(depth="depth_ft", unit="F", time="time_min"),
                  _rows(times=[600.0, 1200.0], depth_scale=0.3048, to_f=True,
                        hours_per_unit=1 / 60))
    record = load_tip(path)
    np.testing.assert_allclose(record.depth, DEPTHS, atol=1e-6)
    np.testing.assert_allclose(record.times, [36000.0, 72000.0])
    np.testing.assert_allclose(record.temperature[1, :, 0], _profile(DEPTHS, 0, 20.0),
                               atol=1e-4)


def test_missing_cells_are_nan(tmp_path):
    rows = _rows()
    rows[3][2] = ""  # wire_2 at 0.9 m
    rows[7][4] = "NA"  # wire_4 at 2.1 m
    rows[8][1] = " "
    record = load_tip(_write(tmp_path, _header(), rows))
    nan = np.argwhere(np.isnan(record.temperature[0]))
    assert nan.tolist() == [[3, 1], [7, 3], [8, 0]]
    assert np.isfinite(record.temperature).sum() == DEPTHS.size * 4 - 3
    assert math.isfinite(record.noise)


def test_record_checks_its_shapes():
    with pytest.raises(InputError, match="n_wires=2"):
        TipRecord(DEPTHS, np.zeros((1, DEPTHS.size, 3)), ("a", "b"), None, 0.1)
    with pytest.raises(InputError, match="times=None"):
        TipRecord(DEPTHS, np.zeros((2, DEPTHS.size, 1)), ("a",), None, 0.1)
    with pytest.raises(InputError, match="strictly increasing"):
        TipRecord(DEPTHS[::-1], np.zeros((DEPTHS.size, 1)), ("a",), None, 0.1)
    with pytest.raises(InputError, match="noise"):
        TipRecord(DEPTHS, np.zeros((DEPTHS.size, 1)), ("a",), None, 0.0)
    one = TipRecord(DEPTHS, np.zeros((DEPTHS.size, 1)), ("a",), None, 0.1)
    assert one.temperature.shape == (1, DEPTHS.size, 1)


# -- noise -----------------------------------------------------------------------


@pytest.mark.parametrize("sigma, wires", [(0.1, 8), (0.3, 4), (0.1, 1)])
def test_noise_estimate_recovers_white_noise(sigma, wires):
    rng = np.random.default_rng(4)
    # uneven depths: the estimator's weights must still give the noise's std
    depth = np.cumsum(rng.uniform(0.2, 0.4, 40))
    length = depth[-1]
    # the wires' profiles differ by 10 % (an off-centre cage); the one wire's
    # record has no other wire to take the head's and toe's curvature out, so it
    # runs on a longer shaft (less of the record is curved)
    scale = 1.0 + 0.1 * np.cos(np.arange(wires) * 2 * np.pi / max(wires, 2))
    if wires == 1:
        depth, length = np.cumsum(rng.uniform(0.2, 0.4, 120)), 40.0
    clean = np.stack([np.stack([18.0 + scale[j] * (_profile(depth, 0, t, length)
                                                   - 18.0) for j in range(wires)],
                               axis=1) for t in (12.0, 24.0)])
    noisy = clean + sigma * rng.standard_normal(clean.shape)
    assert estimate_noise(noisy, depth) == pytest.approx(sigma, rel=0.15)
    # what the signal alone reads (the floor where it reads less)
    assert estimate_noise(clean, depth) <= max(0.5 * sigma, NOISE_FLOOR)


def test_noise_estimate_floors_lines_and_ignores_missing():
    depth = np.cumsum(np.linspace(0.2, 0.5, 20))
    line = (3.0 + 0.7 * depth)[None, :, None] * np.ones((2, 1, 4))
    assert estimate_noise(line, depth) == NOISE_FLOOR  # a straight line: e == 0
    rng = np.random.default_rng(1)
    noisy = line + 0.2 * rng.standard_normal(line.shape)
    noisy[0, ::3, 1] = np.nan
    assert estimate_noise(noisy, depth) == pytest.approx(0.2, rel=0.2)


# -- bad files -------------------------------------------------------------------


def _raises(path, *fragments):
    with pytest.raises(InputError) as info:
        load_tip(path)
    for fragment in (path.name, *fragments):
        assert fragment in str(info.value), (fragment, str(info.value))


def test_no_depth_and_no_wire_columns(tmp_path):
    rows = _rows()
    _raises(_write(tmp_path, ["time_h"] + _header()[1:], [["1"] + r[1:] for r in rows]),
            "no depth column")
    _raises(_write(tmp_path, ["depth_m"], [r[:1] for r in rows]), "no wire columns")


@pytest.mark.parametrize("name, unit", [("wire_1_K", "_K"), ("depth_in", "_in"),
                                        ("time_y", "_y"), ("wire1", "(none)")])
def test_unknown_unit_suffix(tmp_path, name, unit):
    header = _header(time="time_h")
    column = {"wire": 2, "depth": 1, "time": 0}[name.split("_")[0].rstrip("1")]
    header[column] = name
    _raises(_write(tmp_path, header, _rows(times=[1.0])), repr(name), unit,
            "unknown unit suffix")


def test_non_numeric_cell(tmp_path):
    rows = _rows()
    rows[5][3] = "21,3".replace(",", ";")
    path = _write(tmp_path, _header(), rows)
    _raises(path, "line 7", "'wire_3_C'", "'21;3'", "not a number")


def test_empty_depth_cell(tmp_path):
    rows = _rows()
    rows[2][0] = ""
    _raises(_write(tmp_path, _header(), rows), "line 4", "'depth_m'", "empty")


@pytest.mark.parametrize("z, word", [(0.6, "repeats"), (0.1, "is above")])
def test_depths_not_increasing(tmp_path, z, word):
    rows = _rows()
    rows[3][0] = f"{z}"  # after 0.6 m
    _raises(_write(tmp_path, _header(), rows), "line 5", "'depth_m'", f"{z:g} m",
            word, "strictly increasing")


def test_too_few_depths(tmp_path):
    _raises(_write(tmp_path, _header(time="time_h"), _rows(DEPTHS[:4], times=[6.0])),
            "4 depths at 6 h", "at least 5")


def test_temperature_out_of_range(tmp_path):
    rows = _rows()
    rows[10][4] = "120.5"
    _raises(_write(tmp_path, _header(), rows), "line 12", "'wire_4_C'", "120.5",
            "[-30, 100]")
    rows = _rows(to_f=True)  # Fahrenheit values in a Celsius column
    _raises(_write(tmp_path, _header(), rows), "outside [-30, 100]", "_F")


def test_bad_times(tmp_path):
    rows = _rows(times=[-1.0, 2.0])
    _raises(_write(tmp_path, _header(time="time_h"), rows), "line 2", "'time_h'",
            "negative")
    rows = _rows(times=[12.0, 6.0])
    _raises(_write(tmp_path, _header(time="time_h"), rows),
            f"line {DEPTHS.size + 2}", "6 h comes after 12 h", "ascending")


def test_times_at_other_depths(tmp_path):
    rows = _rows(times=[12.0]) + _rows(DEPTHS[:-1], times=[24.0])
    _raises(_write(tmp_path, _header(time="time_h"), rows), "at 24 h",
            f"line {DEPTHS.size + 2}", "missing 9.9", "extra none", "same depths")


def test_dead_wire(tmp_path):
    rows = _rows()
    for row in rows:
        row[2] = ""
    _raises(_write(tmp_path, _header(), rows), "'wire_2_C'", "no readings", "dead")


def test_ragged_row_and_duplicate_wire(tmp_path):
    rows = _rows()
    rows[4] = rows[4][:-1]
    _raises(_write(tmp_path, _header(), rows), "line 6", "ragged")
    header = _header()
    header[3] = "wire_2_F"
    _raises(_write(tmp_path, header, _rows()), "'wire_2'", "two columns")


def test_missing_file_and_bad_noise(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_tip(tmp_path / "none.csv")
    with pytest.raises(InputError, match="noise=-0.1"):
        load_tip(_write(tmp_path, _header(), _rows()), noise=-0.1)


# -- dshaft result files ---------------------------------------------------------


@pytest.fixture(scope="module")
def shaft_run(tmp_path_factory):
    """A 3 m shaft at spacing 0.2 m, 3 h of curing, probes on four wires."""
    scene = drilled_shaft(length=3.0, diameter=0.9, spacing=0.2,
                          soil=Soil(extent=0.6, depth_below_toe=0.6))
    probes = cage_probes(scene, cables=4, every=0.3)
    path = tmp_path_factory.mktemp("tip") / "shaft.h5"
    result = dshaft.run(scene, duration=3 * 3600.0, sample_every=3600.0,
                        probes=probes, output=path)
    return path, result, probes


def test_result_file(shaft_run):
    path, result, probes = shaft_run
    record = load_tip(path)
    n_wires = 4
    temperature = np.asarray(result.probes["temperature"])
    n_depths = temperature.shape[1] // n_wires
    assert record.wires == tuple(f"wire_{k + 1}" for k in range(n_wires))
    assert record.temperature.shape == (temperature.shape[0], n_depths, n_wires)
    # cage_probes writes depth by depth, wire by wire: that is the record's layout
    np.testing.assert_allclose(record.temperature,
                               temperature.reshape(-1, n_depths, n_wires), rtol=1e-6)
    np.testing.assert_allclose(record.times, np.asarray(result.times), rtol=1e-6)
    points = np.asarray(result.probes["points"]).reshape(n_depths, n_wires, 3)
    np.testing.assert_allclose(record.depth, -points[..., 2].mean(axis=1), atol=1e-9)
    # the probes interpolate the field where they were asked for
    np.testing.assert_allclose(record.depth, np.arange(0.0, 3.0 + 1e-9, 0.3),
                               atol=1e-9)
    np.testing.assert_allclose(points[..., :2], probes.reshape(n_depths, n_wires, 3)
                               [..., :2], atol=1e-9)
    assert record.noise >= NOISE_FLOOR and record.source == str(path)
    assert np.all(np.diff(record.times) > 0) and record.temperature.max() > 25.0
    with pytest.raises(InputError, match="noise=0"):
        load_tip(path, noise=0)


def test_result_files_that_are_not_tip_records(tmp_path, shaft_run):
    slab = dshaft.run(thermal_slab(thickness=0.5, spacing=0.1), duration=600.0,
                      sample_every=300.0, output=tmp_path / "slab.h5")
    assert slab.probes
    with pytest.raises(InputError, match="'thermal_slab' result"):
        load_tip(tmp_path / "slab.h5")
    path, result, _ = shaft_run
    other = tmp_path / "two_probes.h5"
    with h5py.File(path) as src, h5py.File(other, "w") as dst:
        for key in src:
            src.copy(key, dst)
        dst.attrs.update(src.attrs)
        del dst["probes/points"], dst["probes/temperature"]
        dst["probes/points"] = np.asarray(result.probes["points"])[:9]
        dst["probes/temperature"] = np.asarray(result.probes["temperature"])[:, :9]
    with pytest.raises(InputError, match="not one per wire"):
        load_tip(other)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(InputError, match="not a dshaft result"):
        load_tip(foreign)
