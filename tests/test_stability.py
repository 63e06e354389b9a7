"""Numerical stability under stress: time-step limits, stiffness contrast, long runs,
the NaN guard, float32 against float64, and property-based input handling."""

import math

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dshaft
from dshaft import scenes, timestep
from dshaft.errors import InputError, SimulationError, StabilityError
from dshaft.io import scene_from_dict

MECH_BUILDERS = ("ball_stack", "ball_chain", "fcc_block", "binary_collision")


def _kicked_block(**kwargs):
    scene = scenes.fcc_block(cells=(3, 3, 3), kn=1e7, **kwargs)
    rng = np.random.default_rng(0)
    vel = rng.normal(0, 0.1, scene.state.velocity.shape)
    return scene.with_state(scene.state._replace(velocity=vel - vel.mean(0)))


def _energy_error(result):
    total = np.asarray(result.energy["total"])
    assert np.all(np.isfinite(total))
    # Relative to the energy in play (a loaded scene starts with none).
    scale = max(abs(total[0]), float(np.max(np.abs(result.energy["external"]))))
    dev = np.abs(total - total[0]) / scale
    half = len(dev) // 2
    return float(dev[:half].max()), float(dev[half:].max())


@pytest.mark.parametrize("safety", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("which", ["chain", "block"])
def test_energy_bounded_up_to_099_of_critical(which, safety):
    scene = (scenes.ball_chain(20, restitution=1.0) if which == "chain"
             else _kicked_block(restitution=1.0))
    h = timestep.critical_time_step(scene.config, scene.params)
    result = dshaft.run(scene, n_steps=3000, dt=safety * h, sample_every=10)
    first, second = _energy_error(result)
    # Velocity Verlet: the sampled energy oscillates (amplitude grows as dt nears the
    # limit) but must not grow in time.
    assert second < 1.5 * first + 1e-3
    assert second < 1.5


def test_larger_dt_is_refused_naming_the_limit():
    scene = scenes.ball_chain(20)
    h = timestep.critical_time_step(scene.config, scene.params)
    with pytest.raises(StabilityError) as info:
        dshaft.run(scene, n_steps=10, dt=1.01 * h)
    assert f"{h:.6g}" in str(info.value)
    assert "critical" in str(info.value)


def _builder_scenes():
    yield scenes.ball_stack()
    yield scenes.ball_chain(30)
    yield _kicked_block(restitution=0.8)
    yield _kicked_block(ks=3e6, restitution=0.8)
    yield scenes.fcc_block(cells=(2, 2, 3), orientation="111", kn=1e7, gravity=9.81)
    yield scenes.binary_collision()
    yield scenes.binary_collision(contact="linear", kn=1e5, restitution=0.5)
    yield scenes.with_load(scenes.fcc_block(cells=(2, 2, 2), kn=1e7), "half_sine",
                           "top", amplitude=10.0, duration=1e-4)


@pytest.mark.parametrize("scene", list(_builder_scenes()),
                         ids=lambda s: s.config.builder)
def test_automatic_dt_is_stable_on_every_builder(scene):
    result = dshaft.run(scene, n_steps=1500, sample_every=15)
    assert result.dt <= dshaft.simulate.DEFAULT_SAFETY * result.critical_dt * (1 + 1e-9)
    assert np.all(np.isfinite(np.asarray(result.final.position)))
    first, second = _energy_error(result)
    assert max(first, second) < 0.2


def test_stiffness_contrast_1000_to_1_with_automatic_dt():
    scene = _kicked_block(restitution=1.0)
    cfg = scene.config
    z = cfg.reference[:, 2]
    stiff = (z[cfg.bond_i] < z.mean()) & (z[cfg.bond_j] < z.mean())
    kn = np.where(stiff, 1e10, 1e7)  # "concrete" below, "soil" above
    scene = scene.with_params(kn=kn)
    result = dshaft.run(scene, n_steps=3000, sample_every=30)
    soft = timestep.critical_time_step(cfg, dict(scene.params, kn=np.float64(1e7)))
    assert result.dt < soft / 10  # the stiff part sets the step
    first, second = _energy_error(result)
    assert second < 1.5 * first + 1e-3 and second < 0.2


def test_a_million_steps_bounded_energy_and_no_drift():
    scene = scenes.ball_chain(3, restitution=1.0)
    result = dshaft.run(scene, n_steps=10**6, sample_every=1000)
    total = np.asarray(result.energy["total"])
    e0 = total[0]
    assert len(total) == 1001
    assert np.max(np.abs(total - e0)) / e0 < 2e-2
    drift = abs(total[-100:].mean() - total[1:101].mean()) / e0
    assert drift < 1e-3


def test_nan_guard_names_step_particle_quantity_and_keeps_samples(tmp_path):
    # Negative damping: a stable step, but the chain gains energy exponentially.
    scene = scenes.ball_chain(10, restitution=1.0).with_params(damping=np.float64(-0.3))
    out = tmp_path / "blown.h5"
    dt = 0.005
    with pytest.raises(SimulationError) as info:
        dshaft.run(scene, n_steps=20000, dt=dt, sample_every=100, output=str(out))
    msg = str(info.value)
    assert "step" in msg and "particle" in msg
    assert any(q in msg for q in ("displacement", "velocity", "force"))
    step_no = int(msg.split("step ")[1].split(" ")[0])
    assert 0 < step_no < 20000
    partial = info.value.partial
    assert partial is not None and len(partial.times) >= 2
    times = np.asarray(partial.times)
    assert np.all(times <= step_no * dt + 1e-9) and times[-1] > 0
    assert np.all(np.isfinite(np.asarray(partial.energy["total"])))
    assert out.exists()


def _chain_arrival(dtype_name):
    jax.config.update("jax_enable_x64", dtype_name == "float64")
    try:
        scene = scenes.ball_chain(100, restitution=1.0)
        result = dshaft.run(scene, duration=25.0, receivers={"velocity": [5]},
                            sample_every=1)
        t = np.asarray(result.times, float)
        v = np.abs(np.asarray(result.receivers["velocity"], float)[:, 0, 2])
        k = int(np.nonzero(v >= 0.01)[0][0])
        return t[k - 1] + (t[k] - t[k - 1]) * (0.01 - v[k - 1]) / (v[k] - v[k - 1])
    finally:
        jax.config.update("jax_enable_x64", True)


def test_float32_matches_float64_on_the_chain_arrival():
    # Displacements from the reference keep float32 within 1e-4 of float64 on the
    # 1 % first arrival, 94 balls down the chain.
    a64, a32 = _chain_arrival("float64"), _chain_arrival("float32")
    assert abs(a32 - a64) / a64 < 1e-4


def test_float32_matches_float64_on_block_energy():
    scene = _kicked_block(restitution=0.5)
    runs = {}
    for name in ("float64", "float32"):
        jax.config.update("jax_enable_x64", name == "float64")
        try:
            r = dshaft.run(scene, n_steps=400, sample_every=40)
            runs[name] = (np.asarray(r.final.position, float),
                          np.asarray(r.energy["kinetic"], float))
        finally:
            jax.config.update("jax_enable_x64", True)
    # Positions: float32 resolution of the reference coordinates (~0.2 m) is 1e-8 m.
    np.testing.assert_allclose(runs["float32"][0], runs["float64"][0], atol=1e-6)
    np.testing.assert_allclose(runs["float32"][1], runs["float64"][1], rtol=1e-3,
                               atol=1e-3 * runs["float64"][1].max())


# --- property-based input handling -----------------------------------------------

PROPS = settings(max_examples=8, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])
JUNK = st.one_of(
    st.sampled_from([-1.0, 0.0, math.nan, math.inf, -math.inf, "abc", None, [1, 2],
                     {"a": 1}, -1e300, ()]),
    st.floats(max_value=-1e-9, allow_nan=False),
)


def _valid_chain():
    return st.builds(
        scenes.ball_chain, n_balls=st.sampled_from([2, 5]),
        spacing=st.floats(0.05, 2.0), mass=st.floats(0.1, 10.0),
        kn=st.floats(10.0, 1e6), restitution=st.floats(0.05, 1.0),
        impulse_velocity=st.floats(-3.0, 3.0))


def _valid_block():
    return st.builds(
        scenes.fcc_block, cells=st.sampled_from([(1, 1, 1), (2, 1, 2)]),
        spacing=st.floats(0.01, 0.5), density=st.floats(100.0, 1e4),
        kn=st.floats(1e3, 1e9), restitution=st.floats(0.05, 1.0),
        gravity=st.sampled_from([0.0, 9.81]), fixed=st.sampled_from(["bottom", "none"]))


def _valid_other():
    return st.one_of(
        st.builds(scenes.ball_stack, n_balls=st.sampled_from([2, 4]),
                  diameter=st.floats(0.1, 2.0), mass=st.floats(0.1, 10.0),
                  kn=st.floats(100.0, 1e5), restitution=st.floats(0.05, 1.0)),
        st.builds(scenes.binary_collision, radius=st.floats(1e-3, 0.1),
                  velocity=st.floats(0.01, 5.0), restitution=st.floats(0.05, 1.0)),
    )


@PROPS
@given(st.one_of(_valid_chain(), _valid_block(), _valid_other()))
def test_random_valid_scenes_run(scene):
    result = dshaft.run(scene, n_steps=20)
    assert np.all(np.isfinite(np.asarray(result.final.position)))
    assert np.all(np.isfinite(np.asarray(result.energy["total"])))


VALID_ARGS = {
    "ball_stack": dict(n_balls=3, diameter=1.0, mass=1.0, kn=1e3, restitution=0.5,
                       gravity=9.81),
    "ball_chain": dict(n_balls=3, spacing=1.0, mass=1.0, kn=1e3, restitution=0.5,
                       impulse_velocity=1.0),
    "fcc_block": dict(cells=(1, 1, 1), spacing=0.1, density=1000.0, kn=1e6, ks=0.0,
                      restitution=1.0, gravity=0.0, fixed="bottom", orientation="100"),
    "binary_collision": dict(radius=0.01, density=2500.0, velocity=1.0,
                             contact="hertz", youngs=7e10, poisson=0.2,
                             restitution=1.0),
}


@PROPS
@given(builder=st.sampled_from(MECH_BUILDERS), data=st.data())
def test_random_invalid_builder_arguments_raise_input_error(builder, data):
    args = dict(VALID_ARGS[builder])
    key = data.draw(st.sampled_from(sorted(args)))
    value = data.draw(JUNK)
    args[key] = value
    try:
        getattr(scenes, builder)(**args)
    except InputError:
        return
    # Some junk is valid for some keys (0 gravity, 0 ks, negative impulse): then
    # the scene must be usable.
    scene = getattr(scenes, builder)(**args)
    try:
        dshaft.run(scene, n_steps=2)
    except SimulationError:  # e.g. an impulse of 1e300 m/s: a documented refusal
        pass


def _toml_value():
    return st.one_of(
        st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6), st.booleans(),
        st.lists(st.integers(-2, 4), max_size=4),
        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    )


def _toml_doc():
    keys = sorted({k for args in VALID_ARGS.values() for k in args}) + ["bogus"]
    scene = st.fixed_dictionaries(
        {"builder": st.sampled_from(list(MECH_BUILDERS) + ["ball_chian", "", "run"])},
        optional={k: _toml_value() for k in keys},
    )
    run = st.fixed_dictionaries({}, optional={
        "n_steps": st.sampled_from([1, 3, 0, -2, 2.5, "x"]),
        "dt": st.sampled_from([1e-9, -1.0, 0.0, "x", 1e9]),
        "sample_every": st.sampled_from([1, 0, "x"]),
        "safety": st.sampled_from([0.5, 0.9]),
        "nonsense": st.integers(),
    })
    return st.one_of(
        st.fixed_dictionaries({"scene": scene}, optional={"run": run}),
        st.dictionaries(st.text(max_size=5), _toml_value(), max_size=3),
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_toml_doc())
def test_random_toml_documents_parse_or_raise_input_error(doc):
    try:
        scene, run = scene_from_dict(doc)
    except InputError:
        return
    if scene.n_particles > 64:
        return  # a valid but large random scene: parsing is what is tested here
    run.setdefault("n_steps", 2) if "duration" not in run else None
    try:
        dshaft.run(scene, **run)
    except InputError:
        pass


def test_toml_valid_document_runs():
    doc = {"scene": {"builder": "ball_chain", "n_balls": 4, "restitution": 0.5},
           "run": {"n_steps": 5}}
    scene, run = scene_from_dict(doc)
    result = dshaft.run(scene, **run)
    assert result.summary["n_steps"] == 5
