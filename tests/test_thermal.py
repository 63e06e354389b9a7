"""Thermal curing model: references, invariants, gradients, compilation, bad input."""

import math

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError, StabilityError
from dshaft.lattice import fcc_box
from dshaft.thermal import Mix, Soil, from_table, hydration, network, validation
from dshaft.thermal import run as thermal_run
from dshaft.thermal.geometry import build_grid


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
    t, temp = validation.adiabatic_reference()
    assert t / 3600 == pytest.approx(11.789, abs=5e-4)
    assert temp == pytest.approx(48.470, abs=5e-4)
    assert validation.slab_reference(1.0, 86400) == pytest.approx(35.8909, abs=1e-4)
    assert validation.slab_reference(1.0, 7 * 86400) == pytest.approx(175.6015, abs=1e-4)
    assert validation.slab_reference(0.5, 86400) == pytest.approx(33.4049, abs=1e-4)


def test_grid_is_the_fcc_box_lattice():
    lat = fcc_box((3, 2, 4), 0.1)
    n = np.rint(lat.position.max(0) / (0.1 / math.sqrt(2))).astype(int) + 1
    grid = build_grid(0.1, (0, 0, 0), n, inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: np.zeros(len(p), bool))
    ours = {tuple(np.round(p, 9)) for p in grid.node_positions()}
    theirs = {tuple(np.round(p, 9)) for p in lat.position}
    assert ours == theirs
    assert int((grid.bond_weight > 0).sum()) == lat.n_bonds
    # the network's on-the-fly weights list every bond twice, the first six
    # directions exactly as the grid's bond table
    weights = network.neighbour_weights(grid)
    assert (weights > 0).sum() == 2 * lat.n_bonds
    np.testing.assert_array_equal(weights[:6], grid.bond_weight)


def test_symmetry_plane_weights_match_grid():
    scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2,
                                        soil=Soil(extent=0.6, depth_below_toe=0.4))
    grid = scene.config.grid
    np.testing.assert_array_equal(network.neighbour_weights(grid)[:6], grid.bond_weight)
    assert grid.weight[0, 0, grid.shape[2] - 1 - (grid.shape[2] - 1) % 2] == 0.25


def test_surface_area_flat_face_exact_and_cylinder_close():
    d = 0.1
    u = d / math.sqrt(2)
    grid = build_grid(d, (0, 0, 0), (2, 2, 6), inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: p[:, 2] > 5 * u + 1e-9, periodic=(True, True, False))
    assert grid.air_area.sum() == pytest.approx((2 * u) ** 2, rel=1e-12)
    scene = dshaft.scenes.thermal_cylinder(radius=0.9, length=0.5, spacing=0.05)
    cfg = scene.config
    lateral = 2 * math.pi * 0.9 * cfg.dim("length") / 4  # quarter model
    assert cfg.grid.air_area.sum() == pytest.approx(lateral, rel=0.03)


def test_slab_matches_fourier_series():
    scene = dshaft.scenes.thermal_slab(spacing=0.04)
    res = dshaft.run(scene, duration=86400.0, sample_every=21600.0)
    got = float(np.asarray(res.probes["temperature"])[-1, 0])
    assert got == pytest.approx(validation.slab_reference(1.0, 86400.0), rel=5e-4)


def test_semi_infinite_and_isotropy():
    case = validation._semi_infinite(True, None)[0]
    assert case["passed"], case
    rates = [validation.isotropy_rate(d, 8) for d in ((1, 0, 0), (1, 1, 0), (1, 1, 1))]
    for rate, ref in rates:
        assert rate == pytest.approx(ref, rel=0.05)


def _balance(res):
    e = {k: np.asarray(v) for k, v in res.energy.items()}
    return np.max(np.abs(e["balance_error"])) / np.max(np.abs(e["stored"]))


def test_energy_balance_round_off_shaft_with_daily_cycle():
    air = dshaft.thermal.daily_cycle(25.0, 8.0, days=2)
    scene = dshaft.scenes.drilled_shaft(spacing=0.2, air_temperature=air)
    res = dshaft.run(scene, duration=86400.0, sample_every=3 * 3600.0)
    e = {k: np.asarray(v) for k, v in res.energy.items()}
    assert e["generated"][-1] > 1e8 and abs(e["convected"][-1]) > 1e5
    assert _balance(res) < 1e-13
    assert res.summary["energy_balance_error"] < 1e-13


def test_slab_stored_heat_equals_capacity_times_rise():
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    res = dshaft.run(scene, duration=86400.0, sample_every=43200.0)
    grid = scene.config.grid
    cap = 2.4e6 * grid.spacing**3 / math.sqrt(2) * grid.weight
    rise = np.asarray(res.final.state.temperature) - np.asarray(scene.state.temperature)
    assert float(np.asarray(res.energy["stored"])[-1]) == pytest.approx(
        float((cap * rise).sum()), rel=1e-12)
    assert _balance(res) < 1e-13


def _shaft():
    return dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2, interface_width=0.5,
                                       soil=Soil(extent=0.6, depth_below_toe=0.6))


PROBES = [(0.0, 0.0, -1.0), (0.55, 0.0, -1.0)]


def _probe_sum(scene, dt):
    res = dshaft.run(scene, duration=12 * 3600.0, sample_every=4 * 3600.0, dt=dt,
                     probes=PROBES)
    temp = res.probes["temperature"]
    return temp[-1, 0] + 2.0 * temp[-1, 1]


def test_gradients_match_finite_differences():
    scene = _shaft()
    dt = 3600.0
    layer = int(np.argmin(np.abs(scene.config.grid.positions()[0, 0, :, 2] + 1.0)))
    names = ["k_u", "H_u", "tau", "beta", "soil_k"]

    def f(values):
        params = {n: values[n] for n in names}
        params["radius"] = jnp.asarray(scene.params["radius"]).at[layer].add(values["dr"])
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
    eager = float(_probe_sum(scene, 3600.0))
    jitted = jax.jit(lambda k: _probe_sum(scene.with_params(k_u=k), 3600.0))
    assert float(jitted(jnp.asarray(scene.params["k_u"]))) == pytest.approx(eager,
                                                                          rel=1e-12)
    before = thermal_run.compiled_chunk.cache_info().misses
    dshaft.run(scene.with_params(k_u=1.9), duration=12 * 3600.0, sample_every=4 * 3600.0,
               dt=3600.0, probes=PROBES)
    dshaft.run(scene.with_params(k_u=2.3, H_u=4.0e5), duration=12 * 3600.0,
               sample_every=4 * 3600.0, dt=3600.0, probes=PROBES)
    assert thermal_run.compiled_chunk.cache_info().misses == before
    fn = thermal_run.compiled_chunk(scene.config, tuple(
        int(i) for i in thermal_run.probe_nodes(scene.config, PROBES)), 3, 4, "diffrax")
    assert fn._cache_size() == 1
    with pytest.raises(InputError, match="dt=None"):
        jax.jit(lambda k: _probe_sum(scene.with_params(k_u=k), None))(2.0)


def test_diffrax_and_scan_agree():
    scene = _shaft()
    a = dshaft.run(scene, duration=8 * 3600.0, sample_every=4 * 3600.0, probes=PROBES)
    b = dshaft.run(scene, duration=8 * 3600.0, sample_every=4 * 3600.0, probes=PROBES,
                   method="scan")
    np.testing.assert_allclose(np.asarray(a.probes["temperature"]),
                               np.asarray(b.probes["temperature"]), rtol=1e-12)


def test_summary_limits_and_cage_probes():
    scene = dshaft.scenes.drilled_shaft(spacing=0.2, placement_temperature=35.0,
                                        mix=Mix(binder=550.0))
    probes = dshaft.thermal.cage_probes(scene, cables=4, cover=0.075, every=0.3)
    assert probes.shape == (4 * 34, 3)
    assert np.allclose(np.hypot(probes[:, 0], probes[:, 1]), 0.525)
    res = dshaft.run(scene, duration=2 * 86400.0, sample_every=3 * 3600.0, probes=probes)
    s = res.summary
    assert s["exceeds_70C"] and s["peak_temperature"] > 70.0
    assert s["max_difference"] > 0 and -10.0 <= s["max_difference_z"] <= 0.0
    assert s["exceeds_20C"] == (s["max_difference"] > 20.0)
    assert res.probes["temperature"].shape == (17, 4 * 34)
    assert 0 < float(np.max(res.probes["hydration"])) < 1


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="conductivity"):
        Soil(conductivity=-1.0)
    with pytest.raises(InputError, match="conductivity"):
        dshaft.scenes.thermal_slab(conductivity=-2.0)
    with pytest.raises(InputError, match="w_cm"):
        Mix(w_cm=0.9)
    with pytest.raises(InputError, match="must not exceed 1"):
        Mix(c3s=0.7, c2s=0.3)
    with pytest.raises(InputError, match="fly_ash"):
        Mix(fly_ash=0.6, slag=0.5)
    with pytest.raises(InputError, match="binder"):
        from_table("Mix", {"bindr": 400.0}, where="[scene.mix]")
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    with pytest.raises(InputError, match="outside the domain"):
        dshaft.run(scene, duration=3600.0, probes=[(0.0, 0.0, 3.0)])
    with pytest.raises(StabilityError, match="stability limit"):
        dshaft.run(scene, duration=86400.0, dt=1e5, sample_every=1e5)


def test_toml_scene_and_interrupt_keeps_samples(tmp_path, monkeypatch):
    from dshaft.io import load, scene_from_dict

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


def test_default_sampling_records_every_stable_step():
    scene = dshaft.scenes.thermal_slab(spacing=0.1)
    res = dshaft.run(scene, duration=4 * 3600.0)  # dshaft.run's sample_every=1
    assert res.dt == pytest.approx(thermal_run.SAFETY * res.critical_dt)
    assert len(res.times) == math.ceil(4 * 3600.0 / res.dt - 1e-9) + 1


def test_unknown_mix_and_soil_keywords_suggest_the_closest_name():
    import dshaft
    from dshaft import thermal

    with pytest.raises(dshaft.InputError, match="did you mean 'binder'"):
        thermal.Mix(bindr=400.0)
    with pytest.raises(dshaft.InputError, match="did you mean 'conductivity'"):
        thermal.Soil(conductivty=1.5)
