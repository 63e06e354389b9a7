"""``dshaft.validation``: the case record, the registry of producers, the streaming
``dshaft validate`` command and the analytic references."""

import json
import math
import sys
import types
from argparse import Namespace
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from dshaft import cli as dshaft_cli
from dshaft.validation import cli, reference, registry
from dshaft.validation.case import FIELDS, Producer, is_double, make_case

# --- the record ------------------------------------------------------------------


def test_make_case_relative_error_and_pass():
    case = make_case("x", 1.01, 1.0, "m", 2e-2)
    assert case.rel_error == pytest.approx(0.01, rel=1e-12)
    assert case.passed
    assert not make_case("x", 1.03, 1.0, "m", 2e-2).passed
    # a zero reference measures |value|
    assert make_case("x", -3e-4, 0.0, "1", 1e-3).rel_error == pytest.approx(3e-4)
    assert not make_case("x", -3e-3, 0.0, "1", 1e-3).passed


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_value_fails(value):
    case = make_case("x", value, 1.0, "m", 1e9)
    assert not case.passed
    assert not make_case("x", value, 0.0, "1", 1e9).passed


def test_given_error_and_verdict_are_kept():
    case = make_case("ratio", 15.0, 3.0, "1", 0.0, rel_error=0.0, passed=True, note="n")
    assert (case.rel_error, case.passed, case.note) == (0.0, True, "n")
    assert isinstance(case.value, float) and isinstance(case.passed, bool)


def test_record_has_exactly_the_json_fields():
    record = make_case("x", np.float32(2.0), 2.0, "m", 1e-3, note="left out").record()
    assert tuple(record) == FIELDS
    assert json.loads(json.dumps(record)) == record


def test_is_double():
    assert is_double("float64") and is_double(np.float64)
    assert not is_double("float32") and not is_double(np.float32)


# --- the registry ----------------------------------------------------------------

CORE_NAMES = {"stack_energy_initial", "stack_dr_speedup", "block_dr_speedup",
              "chain_wave_error", "love_weber_c11", "hertz_contact_time",
              "restitution_linear", "thermal_adiabatic_final",
              "thermal_slab_generation_24h", "thermal_semi_infinite",
              "thermal_fcc_isotropy_111", "thermal_energy_balance",
              "thermal_stress_restrained", "thermal_stress_free"}


def _fake_package(monkeypatch, producers, name="fake_dshaft_cases"):
    """Install a module ``name`` with ``PRODUCERS`` and an entry point naming it."""
    module = types.ModuleType(name)
    module.PRODUCERS = producers
    monkeypatch.setitem(sys.modules, name, module)
    ep = EntryPoint(name="fake", value=f"{name}:PRODUCERS", group=registry.GROUP)
    monkeypatch.setattr("importlib.metadata.entry_points",
                        lambda group: [ep, ep] if group == registry.GROUP else [])


def test_core_producers_present():
    assert all(isinstance(p, Producer) and p.names for p in registry.CORE)
    names = [n for p in registry.CORE for n in p.names]
    assert CORE_NAMES <= set(names)
    assert len(names) == len(set(names))


def test_entry_point_producer_is_picked_up_once(monkeypatch):
    extra = Producer(("fake_case",), lambda fast, plots, dtype: [])
    _fake_package(monkeypatch, [extra])
    found = registry.producers()
    assert found[: len(registry.CORE)] == list(registry.CORE)
    assert found[len(registry.CORE):] == [extra]


def test_entry_point_that_is_not_producers_is_named(monkeypatch):
    _fake_package(monkeypatch, [lambda fast, plots, dtype: []])
    with pytest.raises(TypeError, match="fake"):
        registry.producers()


def test_only_selects_producers_by_prefix():
    p = Producer(("stack_energy_initial", "stack_static_top"), None)
    assert p.wanted(None) and p.wanted(["stack_static"]) and p.wanted(["x", "stack"])
    assert not p.wanted(["chain"])


# --- the command -----------------------------------------------------------------


def _fakes(seen, capsys):
    """Two producers; the second records what had been printed when it started."""
    def first(fast, plots, dtype):
        seen["dtype"] = dtype
        return [make_case("fake_first", 1.0, 1.0, "m", 1e-3),
                make_case("other_case", 1.0, 1.0, "m", 1e-3)]

    def second(fast, plots, dtype):
        seen["before_second"] = capsys.readouterr()
        return [make_case("fake_second", 2.0, 1.0, "m", 1e-3)]  # fails

    def never(fast, plots, dtype):
        raise AssertionError("a producer outside --only ran")

    return [Producer(("fake_first", "other_case"), first),
            Producer(("fake_second",), second), Producer(("unwanted",), never)]


def test_rows_stream_as_producers_finish(monkeypatch, capsys):
    seen = {}
    monkeypatch.setattr(registry, "producers", lambda: _fakes(seen, capsys))
    args = Namespace(json=False, fast=True, plots=None, only=["fake"],
                     dtype="float64")
    assert cli.main(args) == 1  # fake_second fails
    early = seen["before_second"].out.splitlines()
    assert early[0] == "dshaft validate (float64, fast): 2 producers"
    assert early[1] == cli.HEADER
    assert early[2].startswith("fake_first ") and early[2].endswith("pass")
    assert early[3].startswith("[1/2] first: 1 cases in ")
    late = capsys.readouterr().out.splitlines()
    assert late[0].startswith("fake_second ") and late[0].endswith("FAIL")
    assert late[1].startswith("[2/2] second: 1 cases in ")
    assert late[2].startswith("1 passed, 1 failed in ")
    assert "other_case" not in "\n".join(early + late)
    assert np.dtype(seen["dtype"]) == np.float64


def test_json_is_one_document_with_progress_on_stderr(monkeypatch, capsys):
    seen = {}
    monkeypatch.setattr(registry, "producers", lambda: _fakes(seen, capsys))
    assert cli.main(Namespace(json=True, fast=True, plots=None, only=["fake_f"],
                             dtype="float32")) == 0
    out = capsys.readouterr()
    records = json.loads(out.out)
    assert [r["name"] for r in records] == ["fake_first"]
    assert set(records[0]) == set(FIELDS)
    assert out.err.startswith("[1/1] first: 1 cases in ")
    assert np.dtype(seen["dtype"]) == np.float32


def test_producers_get_the_dtype_asked_for(monkeypatch, capsys):
    seen = {}
    monkeypatch.setattr(registry, "producers", lambda: _fakes(seen, capsys))
    cli.run_cases(fast=True, only=["fake_first"], dtype="float32")
    assert np.dtype(seen["dtype"]) == np.float32


def test_dshaft_validate_one_real_case(monkeypatch, capsys):
    monkeypatch.setattr(registry, "installed", lambda: [])
    status = dshaft_cli.main(["validate", "--fast", "--only", "love_weber"])
    lines = capsys.readouterr().out.splitlines()
    assert status == 0
    assert lines[0] == "dshaft validate (float64, fast): 1 producers"
    assert lines[2].startswith("love_weber_c11 ") and lines[2].endswith("pass")
    assert lines[3].startswith("[1/1] stress_cases: 1 cases in ")
    assert lines[4].startswith("1 passed, 0 failed")


def test_float32_reaches_the_case(monkeypatch, capsys):
    monkeypatch.setattr(registry, "installed", lambda: [])
    status = dshaft_cli.main(["--float32", "validate", "--fast", "--only", "love_weber",
                              "--json"])
    (record,) = json.loads(capsys.readouterr().out)
    assert status == 0 and record["name"] == "love_weber_c11"
    # a stress summed in float32: the figure is a float32 number (in float64 it
    # is 14142138.1, which float32 cannot hold)
    assert float(np.float32(record["value"])) == record["value"]


# --- the analytic references -----------------------------------------------------


def test_chain_of_two_is_one_oscillator():
    kn, mass, v0 = 4000.0, 1.5, 0.7
    t = np.linspace(0.0, 0.3, 7)
    w = math.sqrt(kn / mass)
    v = reference.chain_velocity(2, kn, mass, v0, t, [0, 1])
    u = reference.chain_displacement(2, kn, mass, v0, t, [1])
    assert v.shape == (7, 2)
    np.testing.assert_allclose(v[:, 0], 0.0)
    np.testing.assert_allclose(v[:, 1], -v0 * np.cos(w * t), atol=1e-14)
    np.testing.assert_allclose(u[:, 0], -v0 * np.sin(w * t) / w, atol=1e-14)


def test_chain_displacement_integrates_velocity():
    t = np.linspace(0.0, 2.0, 4001)
    nodes = [10, 50, 99]
    u = reference.chain_displacement(100, 4000.0, 1.5708, 1.0, t, nodes)
    v = reference.chain_velocity(100, 4000.0, 1.5708, 1.0, t, nodes)
    np.testing.assert_allclose(np.gradient(u, t, axis=0)[1:-1], v[1:-1], atol=2e-4)


def test_hertz_contact_time_against_the_beta_integral():
    # t_c = 2 (delta_max / v) int_0^1 (1 - x^(5/2))^(-1/2) dx, the integral being
    # (2/5) B(2/5, 1/2); delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5).
    radius, density, v, youngs, nu = 0.01, 2500.0, 1.0, 7e10, 0.22
    m_star = 0.5 * density * 4.0 / 3.0 * math.pi * radius**3
    e_star = youngs / (2.0 * (1.0 - nu**2))
    delta = (15 * m_star * v**2 / (16 * e_star * math.sqrt(0.5 * radius))) ** 0.4
    beta = math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
    exact = 2 * delta / v * 0.4 * beta
    got = reference.hertz_contact_time(radius, density, v, youngs, nu)
    assert got == pytest.approx(exact, rel=1e-4)  # 2.868 is rounded: 8e-5


def test_linear_contact_time():
    kn, mass = 1e5, 0.01
    assert reference.linear_contact_time(kn, mass, 0.0) == pytest.approx(
        math.pi * math.sqrt(0.5 * mass / kn), rel=1e-14)
    damped = reference.linear_contact_time(kn, mass, 0.6)
    undamped = math.pi * math.sqrt(0.5 * mass / kn)
    assert damped == pytest.approx(undamped / 0.8, rel=1e-12)


def test_slab_temperature_limits():
    assert reference.slab_temperature(1.0, 86400.0) == pytest.approx(35.8909, abs=1e-4)
    # at t = 0 the series cancels the parabola
    assert abs(reference.slab_temperature(1.0, 0.0)) < 1e-3
    steady = 1000.0 * 1.0 * 1.0 / (2 * 2.0)
    assert reference.slab_temperature(1.0, 1e10) == pytest.approx(steady, rel=1e-12)


def test_semi_infinite_and_decay():
    assert reference.semi_infinite_temperature(0.0, 10.0, 1e-6, 10.0, 30.0) == 10.0
    assert reference.semi_infinite_temperature(5.0, 10.0, 1e-6, 10.0, 30.0) == 30.0
    wave = np.array([1.0, 2.0, 2.0])
    assert reference.sine_decay_rate(2.0, 4.0, wave) == pytest.approx(4.5)


def test_adiabatic_references():
    assert reference.adiabatic_rise(460e3, 400.0, 0.75, 2.4e6) == pytest.approx(57.5)
    # Without activation energy the equivalent age is the age itself.
    t, temp = reference.adiabatic_time_at_age(24 * 3600.0, energy=0.0)
    assert t == pytest.approx(24 * 3600.0, rel=1e-12)
    assert temp == pytest.approx(20.0 + 57.5 * math.exp(-((15 / 24) ** 0.75)))
    t_hot, _ = reference.adiabatic_time_at_age()
    assert t_hot < 0.6 * 24 * 3600.0  # heating speeds the age up


def test_stack_and_lattice_constants():
    assert reference.stack_static_top(2, 1.0, 2.0, 100.0, 10.0) == pytest.approx(0.8)
    assert reference.stack_static_top(9, 1.0, 1.5708, 4000.0, 9.81) == pytest.approx(
        8.0 - 36.0 * 1.5708 * 9.81 / 4000.0, rel=1e-15)
    assert reference.fcc_c11(1e6, 0.1) == pytest.approx(2e7 / math.sqrt(2))
    assert reference.p_wave_speed_100(0.05, 4e6, 1.0) == pytest.approx(100.0)

