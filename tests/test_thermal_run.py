"""Thermal runs end to end: analytic references, heat balance, gradients, jit and
compilation, the two integration paths, the summary, files and bad input."""

import math

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import params as schema
from dshaft.errors import InputError, StabilityError
from dshaft.thermal import Mix, Soil
from dshaft.thermal import run as thermal_run
from dshaft.thermal.config import device_geometry, full_box
from dshaft.thermal.step import hydration_box, run_box
from dshaft.validation import reference
from dshaft.validation.thermal import isotropy_rate, semi_infinite_cases

# Heat balance at round-off of the working precision (relative to the stored heat).
BALANCE = {"float64": 1e-13, "float32": 2e-6}


def test_slab_matches_fourier_series(precision):
    scene = dshaft.scenes.thermal_slab(spacing=0.04)
    res = dshaft.run(scene, duration=86400.0, sample_every=21600.0, dtype=precision)
    temp = np.asarray(res.probes["temperature"])
    assert temp.dtype == np.dtype(precision)
    assert float(temp[-1, 0]) == pytest.approx(reference.slab_temperature(1.0, 86400.0),
                                               rel=5e-4)


def test_semi_infinite_and_isotropy():
    case = semi_infinite_cases(True, None, "float64")[0]
    assert case.passed, case
    for direction in ((1, 0, 0), (1, 1, 0), (1, 1, 1)):
        rate, ref = isotropy_rate(direction, 8, dtype="float64")
        assert rate == pytest.approx(ref, rel=0.05)


def _balance(res):
    e = {k: np.asarray(v, float) for k, v in res.energy.items()}
    return np.max(np.abs(e["balance_error"])) / np.max(np.abs(e["stored"]))


def test_energy_balance_round_off_shaft_with_daily_cycle(precision):
    air = dshaft.thermal.daily_cycle(25.0, 8.0, days=2)
    scene = dshaft.scenes.drilled_shaft(spacing=0.2, air_temperature=air)
    res = dshaft.run(scene, duration=86400.0, sample_every=3 * 3600.0, dtype=precision)
    e = {k: np.asarray(v) for k, v in res.energy.items()}
    assert e["generated"][-1] > 1e8 and abs(e["convected"][-1]) > 1e5
    assert _balance(res) < BALANCE[precision]
    assert res.summary["energy_balance_error"] < BALANCE[precision]


def test_slab_stored_heat_equals_capacity_times_rise(precision):
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    res = dshaft.run(scene, duration=86400.0, sample_every=43200.0, dtype=precision)
    grid = scene.config.grid
    cap = 2.4e6 * grid.spacing**3 / math.sqrt(2) * grid.weight
    rise = np.asarray(res.final.state.temperature) - np.asarray(scene.state.temperature)
    rel = 1e-12 if precision == "float64" else 1e-5
    assert float(np.asarray(res.energy["stored"])[-1]) == pytest.approx(
        float((cap * rise).sum()), rel=rel)
    assert _balance(res) < BALANCE[precision]


def _shaft():
    return dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2, interface_width=0.5,
                                       soil=Soil(extent=0.6, depth_below_toe=0.6))


PROBES = [(0.0, 0.0, -1.0), (0.55, 0.0, -1.0)]


def _probe_sum(scene, dt, probes=PROBES, **kwargs):
    res = dshaft.run(scene, duration=12 * 3600.0, sample_every=4 * 3600.0, dt=dt,
                     probes=probes, **kwargs)
    temp = res.probes["temperature"]
    return temp[-1, 0] + 2.0 * temp[-1, 1]


def test_gradients_match_finite_differences():
    scene = _shaft()
    dt = 3600.0
    layer = int(np.argmin(np.abs(scene.config.grid.positions()[0, 0, :, 2] + 1.0)))
    names = ["k_u", "H_u", "tau", "beta", "soil_k"]

    def f(values):
        params = {n: values[n] for n in names}
        radius = jnp.asarray(scene.params["radius"])
        params["radius"] = radius.at[layer].add(values["dr"])
        return _probe_sum(scene.with_params(**params), dt)

    x0 = {n: jnp.asarray(float(scene.params[n])) for n in names}
    x0["dr"] = jnp.asarray(0.0)
    grad = jax.grad(f)(x0)
    for name, value in x0.items():
        h = 1e-5 * max(abs(float(value)), 1.0) if name != "dr" else 1e-5
        up = dict(x0, **{name: value + h})
        down = dict(x0, **{name: value - h})
        fd = (float(f(up)) - float(f(down))) / (2 * h)
        assert abs(fd) > 0, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-5, abs=1e-12), name


def test_jit_matches_eager_and_compiles_once():
    scene = _shaft()
    probes = [(0.0, 0.0, -0.8), (0.55, 0.0, -0.8)]  # this test's own compiled chunk
    eager = float(_probe_sum(scene, 3600.0, probes))
    jitted = jax.jit(lambda k: _probe_sum(scene.with_params(k_u=k), 3600.0, probes))
    assert float(jitted(jnp.asarray(scene.params["k_u"]))) == pytest.approx(eager,
                                                                          rel=1e-12)
    before = thermal_run.compiled_chunk.cache_info().misses
    other = [float(_probe_sum(scene.with_params(k_u=1.9), 3600.0, probes)),
             float(_probe_sum(scene.with_params(k_u=2.3, H_u=4.0e5), 3600.0, probes))]
    assert thermal_run.compiled_chunk.cache_info().misses == before
    assert len({eager, *other}) == 3  # new values, same program
    idx = tuple(int(i) for i in thermal_run.probe_nodes(scene.config, probes))
    chunk = thermal_run.compiled_chunk(scene.config, idx, 3, 4, "diffrax")
    assert chunk.traces == 1
    # The counter counts: another working dtype is another program.
    _probe_sum(scene, 3600.0, probes, dtype="float32")
    assert chunk.traces == 2
    with pytest.raises(InputError, match="dt=None"):
        jax.jit(lambda k: _probe_sum(scene.with_params(k_u=k), None))(2.0)


def test_diffrax_and_scan_agree(precision):
    # The run plan of ``_probe_sum``: in float64 the diffrax run reuses the compiled
    # chunk of test_gradients_match_finite_differences' central differences.
    scene = _shaft()
    plan = {"duration": 12 * 3600.0, "sample_every": 4 * 3600.0, "dt": 3600.0,
            "probes": PROBES, "dtype": precision}
    a = dshaft.run(scene, **plan)
    b = dshaft.run(scene, **plan, method="scan")
    rtol = 1e-12 if precision == "float64" else 1e-5
    np.testing.assert_allclose(np.asarray(a.probes["temperature"]),
                               np.asarray(b.probes["temperature"]), rtol=rtol)
    assert float(np.asarray(a.probes["temperature"])[-1, 0]) > 26.0  # it heated up


def test_hydration_box_equals_the_whole_grid():
    """Hydration computed only near the concrete gives the whole grid's answer."""
    scene = dshaft.scenes.drilled_shaft(length=3.0, spacing=0.2)
    config = scene.config
    assert run_box(config, scene.params) is None  # the nominal box, smaller than all
    assert hydration_box(config) != full_box(config)
    grown = scene.with_params(radius=np.asarray(scene.params["radius"]) + 0.3)
    assert run_box(config, grown.params) == full_box(config)
    dtype = jnp.float64
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene.params)
    state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene.state)
    geom = device_geometry(config, dtype)
    idx = tuple(int(i) for i in thermal_run.probe_nodes(config, [(0.0, 0.0, -1.5)]))
    dt = jnp.asarray(3600.0, dtype)
    boxed = thermal_run.compiled_chunk(config, idx, 2, 3, "scan")
    whole = thermal_run.compiled_chunk(config, idx, 2, 3, "scan", full_box(config))
    (obs_b, fin_b), (obs_w, fin_w) = (fn(params, geom, state, state.time, dt)
                                      for fn in (boxed, whole))
    np.testing.assert_allclose(np.asarray(fin_b.temperature),
                               np.asarray(fin_w.temperature), rtol=1e-13, atol=1e-12)
    assert float(fin_b.generated) == pytest.approx(float(fin_w.generated), rel=1e-13)


def test_summary_limits_and_cage_probes():
    scene = dshaft.scenes.drilled_shaft(spacing=0.2, placement_temperature=35.0,
                                        mix=Mix(binder=550.0))
    probes = dshaft.thermal.cage_probes(scene, cables=4, cover=0.075, every=0.3)
    assert probes.shape == (4 * 34, 3)
    assert np.allclose(np.hypot(probes[:, 0], probes[:, 1]), 0.525)
    res = dshaft.run(scene, duration=2 * 86400.0, sample_every=3 * 3600.0,
                     probes=probes)
    s = res.summary
    assert s["exceeds_70C"] and s["peak_temperature"] > 70.0
    assert s["max_difference"] > 0 and -10.0 <= s["max_difference_z"] <= 0.0
    assert s["exceeds_20C"] == (s["max_difference"] > 20.0)
    assert res.probes["temperature"].shape == (17, 4 * 34)
    assert 0 < float(np.max(res.probes["hydration"])) < 1


def test_bad_run_input_is_refused():
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    with pytest.raises(InputError, match="outside the domain"):
        dshaft.run(scene, duration=3600.0, probes=[(0.0, 0.0, 3.0)])
    with pytest.raises(StabilityError, match="stability limit"):
        dshaft.run(scene, duration=86400.0, dt=1e5, sample_every=1e5)
    with pytest.raises(InputError, match="method"):
        dshaft.run(scene, duration=3600.0, method="rk4")
    with pytest.raises(InputError, match="cage_probes needs"):
        dshaft.thermal.cage_probes(scene)


def test_toml_scene_and_interrupt_keeps_samples(tmp_path, monkeypatch):
    from dshaft.io import load
    from dshaft.scenes.files import scene_from_dict

    doc = {"scene": {"builder": "drilled_shaft", "length": 3.0, "spacing": 0.2,
                     "mix": {"binder": 380.0, "w_cm": 0.4},
                     "soil": {"extent": 1.0, "depth_below_toe": 1.0}}}
    scene, _ = scene_from_dict(doc)
    assert scene.params["binder"] == 380.0
    calls = {"n": 0}
    real = thermal_run.compiled_chunk

    def flaky(*args):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(thermal_run, "compiled_chunk", flaky)
    monkeypatch.setattr(thermal_run, "_chunks", lambda n, w: [2] * (n // 2))
    out = tmp_path / "shaft.h5"
    res = dshaft.run(scene, duration=8 * 3600.0, sample_every=3600.0, output=out)
    assert res.interrupted
    loaded = load(out)
    assert loaded.interrupted and loaded.probes["temperature"].shape == (5, 1)
    with h5py.File(out) as f:
        assert f["final/temperature"].shape == (scene.n_particles,)
        # every parameter carries its unit from the schema
        for name in scene.params:
            assert f[f"params/{name}"].attrs["unit"] == schema.unit(name) != "", name
        assert f["params/soil_rho_c"].attrs["unit"] == "J/(m^3 K)"


def test_default_sampling_is_hourly_and_a_short_interval_records_every_step():
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    res = dshaft.run(scene, duration=4 * 3600.0)  # sample_every=3600 s by default
    np.testing.assert_allclose(np.asarray(res.times), 3600.0 * np.arange(5))
    n_sub = math.ceil(3600.0 / (thermal_run.SAFETY * res.critical_dt))
    assert res.dt == pytest.approx(3600.0 / n_sub) and n_sub > 1
    every = dshaft.run(scene, duration=4 * 3600.0, sample_every=1.0)
    assert every.dt == pytest.approx(thermal_run.SAFETY * every.critical_dt)
    assert len(every.times) == math.ceil(4 * 3600.0 / every.dt - 1e-9) + 1
