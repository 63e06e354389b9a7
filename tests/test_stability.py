"""Numerical stability under stress (``dshaft.mechanics.timestep`` and the run's
guards): energy bounded up to the critical step (a larger one is refused: see
test_timestep.py), the automatic step on every builder, stiffness contrast, a
million steps, the NaN guard, and float32 against float64."""

import numpy as np
import pytest

import dshaft
from dshaft import scenes
from dshaft.errors import SimulationError
from dshaft.mechanics import timestep
from dshaft.mechanics.driver import DEFAULT_SAFETY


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


def _builder_scenes():
    yield "stack", scenes.ball_stack()
    yield "chain", scenes.ball_chain(30)
    yield "block", _kicked_block(restitution=0.8)
    yield "block_shear", _kicked_block(ks=3e6, restitution=0.8)
    yield "block_111_gravity", scenes.fcc_block(cells=(2, 2, 3), orientation="111",
                                                kn=1e7, gravity=9.81)
    yield "hertz", scenes.binary_collision()
    yield "linear", scenes.binary_collision(contact="linear", kn=1e5, restitution=0.5)
    yield "block_half_sine", scenes.with_load(
        scenes.fcc_block(cells=(2, 2, 2), kn=1e7), "half_sine", "top", amplitude=10.0,
        duration=1e-4)


@pytest.mark.parametrize("scene", [pytest.param(s, id=name)
                                   for name, s in _builder_scenes()])
def test_automatic_dt_is_stable_on_every_builder(scene):
    result = dshaft.run(scene, n_steps=1500, sample_every=15)
    assert result.dt <= DEFAULT_SAFETY * result.critical_dt * (1 + 1e-9)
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


def _chain_arrival(dtype):
    """Time at which ball 5 of a 100-ball chain first moves at 1 % of the impulse."""
    scene = scenes.ball_chain(100, restitution=1.0)
    result = dshaft.run(scene, duration=25.0, receivers={"velocity": [5]},
                        sample_every=1, dtype=dtype)
    t = np.asarray(result.times, float)
    v = np.abs(np.asarray(result.receivers["velocity"], float)[:, 0, 2])
    k = int(np.nonzero(v >= 0.01)[0][0])
    return t[k - 1] + (t[k] - t[k - 1]) * (0.01 - v[k - 1]) / (v[k] - v[k - 1])


def test_float32_matches_float64_on_the_chain_arrival():
    # Displacements from the reference keep float32 within 1e-4 of float64 on the
    # 1 % first arrival, 94 balls down the chain.
    a64, a32 = _chain_arrival("float64"), _chain_arrival("float32")
    assert abs(a32 - a64) / a64 < 1e-4


def test_float32_matches_float64_on_block_energy():
    # The damped block and run plan of test_automatic_dt_is_stable_on_every_builder
    # [block]: in the module's order its float64 run reuses that compiled run (the
    # runs are compile-bound), so only the float32 one compiles here.
    scene = _kicked_block(restitution=0.8)
    runs = {}
    for dtype in ("float64", "float32"):
        r = dshaft.run(scene, n_steps=1500, sample_every=15, dtype=dtype)
        assert r.final.position.dtype == np.dtype(dtype)
        runs[dtype] = (np.asarray(r.final.position, float),
                       np.asarray(r.energy["kinetic"], float))
    # Positions: float32 resolution of the reference coordinates (~0.2 m) is 1e-8 m.
    np.testing.assert_allclose(runs["float32"][0], runs["float64"][0], atol=1e-6)
    np.testing.assert_allclose(runs["float32"][1], runs["float64"][1], rtol=1e-3,
                               atol=1e-3 * runs["float64"][1].max())
