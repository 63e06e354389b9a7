"""``inverse.records``: CSV and result-file round trips, the noise estimators, the
sign convention, every bad-record error, and the first-arrival checks."""

import h5py
import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.scenes.pile_1d import pile_1d
from inverse import (
    Record,
    check_record,
    first_arrival,
    from_blows,
    from_sensors,
    load_record,
)
from inverse.records import STANDARD_GRAVITY

DT = 20e-6  # s
WIDTH = 0.5e-3  # s, the hammer's half-sine
PEAK = 1e-3  # m/s


def _half_sine(t, start, width=WIDTH, amplitude=PEAK):
    phase = (t - start) / width
    return amplitude * np.where((phase > 0) & (phase < 1), np.sin(np.pi * phase), 0.0)


def _echoes(t, start=1e-3):
    """A first arrival and a weaker toe echo 4 ms later."""
    return _half_sine(t, start) + _half_sine(t, start + 4e-3, amplitude=0.3 * PEAK)


def _times(n=400, dt=DT):
    return np.arange(n) * dt


def _write(tmp_path, header, columns, comments=(), name="r.csv"):
    rows = np.column_stack(columns)
    lines = [*comments, ",".join(header)]
    lines += [",".join(f"{x:.12g}" for x in row) for row in rows]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_units_named_in_the_header(tmp_path):
    t = _times()
    v, f = _echoes(t), 1e3 * _half_sine(t, 1e-3, amplitude=1.0)
    path = _write(tmp_path, ["time_ms", "velocity_mm_s", "force_kN"],
                  [t * 1e3, v * 1e3, f / 1e3], comments=["# a PIT export"])
    record = load_record(path)
    np.testing.assert_allclose(record.times, t, atol=1e-12)
    np.testing.assert_allclose(record.velocity[:, 0], v, atol=1e-12)
    np.testing.assert_allclose(record.force, f, rtol=1e-9)
    assert record.n_sensors == 1 and record.blows == 1
    assert record.source == str(path)


def test_units_given_by_the_caller(tmp_path):
    t = _times()
    v = _echoes(t)
    path = _write(tmp_path, ["time", "velocity"], [t * 1e6, v * 1e3])
    record = load_record(path, time_unit="us", velocity_unit="mm/s")
    np.testing.assert_allclose(record.times, t, atol=1e-12)
    np.testing.assert_allclose(record.velocity[:, 0], v, atol=1e-12)


def test_a_unit_missing_or_contradicted_raises(tmp_path):
    t = _times()
    path = _write(tmp_path, ["time", "velocity_m_s"], [t, _echoes(t)])
    with pytest.raises(InputError, match="'time' names no unit.*time_unit="):
        load_record(path)
    path = _write(tmp_path, ["time_s", "velocity_m_s"], [t, _echoes(t)])
    with pytest.raises(InputError, match="says 's' but time_unit='ms'"):
        load_record(path, time_unit="ms")
    with pytest.raises(InputError, match="time_unit='hours' is not one of"):
        load_record(path, time_unit="hours")


def test_blows_are_averaged_and_their_spread_is_the_noise(tmp_path):
    t = _times(2000)
    sigma, n_blows = 2e-5, 8
    rng = np.random.default_rng(0)
    blows = _echoes(t)[:, None] + sigma * rng.standard_normal((t.size, n_blows))
    header = ["time_s"] + [f"velocity_m_s_{k + 1}" for k in range(n_blows)]
    record = load_record(_write(tmp_path, header, [t, blows]))
    assert record.n_sensors == 1 and record.blows == n_blows
    np.testing.assert_allclose(record.velocity[:, 0], blows.mean(axis=1), atol=1e-12)
    assert record.noise[0] == pytest.approx(sigma / np.sqrt(n_blows), rel=0.15)


@pytest.mark.parametrize("start", [10e-3, 0.0], ids=["pretrigger", "second-differences"])
def test_one_blow_noise_is_estimated_from_the_record(start):
    t = _times(2000)
    sigma = 2e-5
    v = _echoes(t, start) + sigma * np.random.default_rng(1).standard_normal(t.size)
    record = from_blows(t, v)
    assert record.noise[0] == pytest.approx(sigma, rel=0.15)


def test_sensors_are_kept_apart_and_oriented_each(tmp_path):
    t = _times(2000)
    rng = np.random.default_rng(2)
    first = _echoes(t) + 1e-5 * rng.standard_normal(t.size)
    second = -0.5 * _echoes(t, 1.2e-3) + 3e-5 * rng.standard_normal(t.size)
    path = _write(tmp_path, ["time_s", "velocity_m_s_1", "velocity_m_s_2"],
                  [t, first, second], comments=["# sensor_radius_m: 0.2, 0.4"])
    record = load_record(path, columns="sensors")
    assert record.n_sensors == 2
    np.testing.assert_allclose(record.velocity, np.stack([first, -second], 1), atol=1e-12)
    np.testing.assert_allclose(record.noise, [1e-5, 3e-5], rtol=0.15)
    np.testing.assert_allclose(record.sensor_radius, [0.2, 0.4])
    assert "sign flipped on sensors 2" in record.source
    assert load_record(path, columns="sensors", sensor_radius=0.5).sensor_radius[1] == 0.5


def test_a_negative_first_arrival_and_force_are_flipped():
    t = _times()
    blows = -np.stack([_echoes(t)] * 3, 1)
    blows += 1e-6 * np.random.default_rng(3).standard_normal(blows.shape)
    record = from_blows(t, blows, force=-_half_sine(t, 1e-3, amplitude=1e3),
                        source="test")
    assert first_arrival(record)["peak"] > 0
    assert record.force.max() == pytest.approx(1e3, rel=0.01)
    assert record.source == ("test (sign flipped: first arrival positive) "
                             "(force sign flipped: hammer force positive)")


def _hann(t, start, width=WIDTH, amplitude=PEAK):
    """A sin^2 pulse and its derivative (continuous, so the trapezoid is exact to
    second order)."""
    phase = (t - start) / width
    inside = (phase > 0) & (phase < 1)
    v = amplitude * np.where(inside, np.sin(np.pi * phase) ** 2, 0.0)
    a = amplitude * np.pi / width * np.where(inside, np.sin(2 * np.pi * phase), 0.0)
    return v, a


@pytest.mark.parametrize("start, tolerance", [(2e-3, 0.01), (0.0, 0.02)],
                         ids=["pretrigger-mean", "linear-trend"])
def test_acceleration_is_integrated_with_the_drift_removed(tmp_path, start, tolerance):
    t = _times(600)
    v, a = _hann(t, start)
    echo_v, echo_a = _hann(t, start + 4e-3, amplitude=0.3 * PEAK)
    offset = 0.05 * np.abs(a).max()
    path = _write(tmp_path, ["time_s", "acceleration_g"],
                  [t, (a + echo_a + offset) / STANDARD_GRAVITY])
    record = load_record(path)
    error = np.abs(record.velocity[:, 0] - (v + echo_v)).max()
    assert error < tolerance * PEAK


def test_a_dshaft_result_file_gives_minus_v_z(tmp_path):
    scene = pile_1d(length=4.0, n_segments=40, hammer=dshaft.Hammer(pulse_width=0.5e-3))
    dshaft.run(scene, duration=3e-3).save(tmp_path / "r.h5")
    result = dshaft.load(tmp_path / "r.h5")
    record = load_record(tmp_path / "r.h5")
    np.testing.assert_allclose(record.velocity[:, 0], -result.receivers["velocity"][:, 0, 2])
    np.testing.assert_allclose(record.force, result.receivers["force"])
    arrival = first_arrival(record)
    assert arrival["peak"] > 0 and "flipped" not in record.source
    assert arrival["width"] == pytest.approx(0.5e-3, rel=0.1)


def _good_rows(n=40):
    t = _times(n)
    return [f"{a:.12g},{b:.12g}" for a, b in zip(t, _half_sine(t, 0.1e-3))]


def _text(edit):
    lines = ["time_s,velocity_m_s", *_good_rows()]
    edit(lines)
    return "\n".join(lines) + "\n"


def _set(row, value):
    def edit(lines):
        lines[row] = value
    return edit


BAD_CSV = {
    "empty": ("", "is empty"),
    "only comments": ("# nothing here\n\n", "is empty"),
    "no time": (_text(_set(0, "velocity_m_s,velocity_m_s_2")), "no time column"),
    "unknown column": (_text(_set(0, "time_s,speed")), "unknown column 'speed'"),
    "two time columns": (_text(_set(0, "time_s,time_ms")), "2 time columns"),
    "no channel": (_text(_set(0, "time_s,force_N")), "no velocity or acceleration"),
    "nan": (_text(_set(5, "8e-05,nan")), r"velocity_m_s is nan at row 5 \(line 6\)"),
    "inf": (_text(_set(3, "inf,0")), r"time_s is inf at row 3 \(line 4\)"),
    "not increasing": (_text(_set(7, "2e-05,0")),
                       r"not strictly increasing: t = 2e-05 s at row 7"),
    "not uniform": (_text(_set(10, "0.000185,0")), r"not uniform.*row 10 \(line 11\)"),
    "too few": ("time_s,velocity_m_s\n" + "\n".join(_good_rows(10)),
                "10 samples; at least 16"),
    "flat": ("time_s,velocity_m_s\n" + "\n".join(f"{k * DT},0" for k in range(40)),
             "no pulse found"),
    "ragged": (_text(_set(4, "6e-05")), "line 5 has 1 fields; the header has 2"),
    "not a number": (_text(_set(4, "6e-05,abc")), "'abc' is not a number"),
    "repeated column": ("time_s,velocity_m_s,velocity_m_s\n" + "\n".join(
        f"{row},0" for row in _good_rows()), "'velocity_m_s' appears twice"),
}


@pytest.mark.parametrize("case", BAD_CSV)
def test_bad_csv_records_raise(tmp_path, case):
    text, message = BAD_CSV[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_record(path)


def test_bad_files_and_options_raise(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_record(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="does not exist"):
        load_record(tmp_path)
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00\x81 not text")
    with pytest.raises(InputError, match="cannot be read as a CSV"):
        load_record(tmp_path / "binary.csv")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(InputError, match="not a dshaft result"):
        load_record(tmp_path / "foreign.h5")
    path = tmp_path / "good.csv"
    path.write_text(_text(lambda lines: None))
    with pytest.raises(InputError, match="columns='blow' must be"):
        load_record(path, columns="blow")
    with pytest.raises(InputError, match="sensor_radius has 2 values; the record has 1"):
        load_record(path, sensor_radius=[0.1, 0.2])


def test_pure_noise_has_no_pulse():
    noise = 1e-5 * np.random.default_rng(4).standard_normal(1000)
    with pytest.raises(InputError, match="no pulse found.*flat or pure noise"):
        from_sensors(_times(1000), noise)
    with pytest.raises(InputError, match="no pulse found"):
        first_arrival(Record(_times(1000), noise, noise=1e-5))


@pytest.mark.parametrize("dt, sigma", [(DT, 0.0), (WIDTH / 8, 0.0), (DT, 0.02 * PEAK)],
                         ids=["25-per-pulse", "8-per-pulse", "noisy"])
def test_first_arrival_of_a_half_sine(dt, sigma):
    t = _times(int(8e-3 / dt), dt)
    start = 1.01e-3
    v = _echoes(t, start) + sigma * np.random.default_rng(5).standard_normal(t.size)
    arrival = first_arrival(from_blows(t, v))
    assert arrival["width"] == pytest.approx(WIDTH, rel=0.10)
    assert arrival["onset"] == pytest.approx(start + WIDTH * np.arcsin(0.1) / np.pi,
                                             abs=dt)
    assert abs(arrival["peak_time"] - (start + WIDTH / 2)) <= 2 * dt
    assert arrival["peak"] == pytest.approx(PEAK, rel=0.1)


def test_check_record():
    t = _times()
    record = from_blows(t, _echoes(t))
    assert check_record(record, duration_needed=6e-3)["width"] == pytest.approx(
        WIDTH, rel=0.1)
    with pytest.raises(InputError, match="lasts 7.98 ms.*2 L/c = 10 ms.*record longer"):
        check_record(record, duration_needed=10e-3)
    with pytest.raises(InputError, match="50 kHz, 5 samples per pulse.*at least 8.*80 kHz"):
        check_record(record, duration_needed=6e-3, pulse_width=0.1e-3)
    coarse = from_blows(_times(100, WIDTH / 5), _echoes(_times(100, WIDTH / 5)))
    with pytest.raises(InputError, match="samples per pulse width"):
        check_record(coarse, duration_needed=6e-3)
