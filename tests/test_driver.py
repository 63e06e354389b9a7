"""dshaft.run on mechanics scenes: oracles, invariants, gradients, sampling,
interruption, compilation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.mechanics import driver, energy
from dshaft.mechanics.simulator import make_simulator
from dshaft.validation.reference import chain_velocity


def test_undamped_chain_matches_exact_discrete_solution():
    n = 30
    scene = dshaft.scenes.ball_chain(n_balls=n, restitution=1.0)
    nodes = [1, 10, 29]
    coarse = dshaft.run(scene, duration=1.0, receivers={"velocity": nodes}, sample_every=1)
    fine = dshaft.run(scene, duration=1.0, dt=coarse.dt / 4,
                      receivers={"velocity": nodes}, sample_every=4)
    errors = []
    for r in (coarse, fine):
        exact = chain_velocity(n, 4000.0, 1.5708, 1.0, np.asarray(r.times), nodes)
        sim = np.asarray(r.receivers["velocity"])[:, :, 2]
        errors.append(np.linalg.norm(sim - exact) / np.linalg.norm(exact))
    assert errors[1] < 0.02
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.1)  # second order


def test_stack_conserves_energy_and_momentum_free_block():
    stack = dshaft.run(dshaft.scenes.ball_stack(), duration=10.0)
    total = np.asarray(stack.energy["total"])
    assert np.max(np.abs(total - total[0])) / total[0] < 1e-3
    assert float(stack.energy["gravitational"][0]) == pytest.approx(554.74, abs=0.01)
    # A free bonded block with random velocities keeps its momentum to round-off.
    block = dshaft.scenes.fcc_block(cells=(2, 2, 2), spacing=0.1, kn=1e6, ks=2e5,
                                    fixed="none")
    rng = np.random.default_rng(1)
    vel = rng.normal(0, 0.1, (block.n_particles, 3))
    block = block.with_state(block.state._replace(velocity=vel))
    r = dshaft.run(block, n_steps=400, receivers={"velocity": list(range(block.n_particles))},
                   sample_every=1)
    mom = np.asarray(r.receivers["velocity"]).sum(1)
    assert np.allclose(mom, vel.sum(0), atol=1e-11)
    # Random velocities excite the highest modes, whose Verlet energy error is
    # about (omega h)^2 / 8 = 0.5 % at the default h = 0.1 h_crit: bounded, no drift.
    e = np.asarray(r.energy["total"])
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-2
    assert float(r.energy["rotational"][-1]) > 0  # shear springs spin particles


def test_bond_breaks_beyond_tension_cutoff_and_stays_broken():
    scene = dshaft.scenes.fcc_block(cells=(1, 1, 2), spacing=0.1, kn=1e5, fixed="bottom",
                                    eps_max=1e-3)
    scene = dshaft.scenes.with_load(scene, "velocity", "top", direction=(0, 0, 1),
                                    amplitude=0.5)
    r = dshaft.run(scene, duration=0.02, receivers={"force": [0]})
    intact = np.asarray(r.final.bond_intact)
    assert (~intact).sum() > 0
    # The top layer now moves away freely: no tension is transmitted any more.
    top = np.asarray(r.final.position)[:, 2] > 0.2
    assert np.all(np.asarray(r.final.velocity)[top, 2] == pytest.approx(0.5))


def test_gradient_matches_central_differences():
    scene = dshaft.scenes.ball_chain(n_balls=12, restitution=0.5)

    def loss(kn, damping):
        r = dshaft.run(scene.with_params(kn=kn, damping=damping), n_steps=200, dt=0.004,
                       receivers={"velocity": [3]})
        return jnp.sum(r.receivers["velocity"][:, 0, 2] ** 2)

    g = jax.grad(loss, argnums=(0, 1))(4000.0, 0.2)
    h_k, h_d = 1e-2, 1e-6
    fd_k = (loss(4000.0 + h_k, 0.2) - loss(4000.0 - h_k, 0.2)) / (2 * h_k)
    fd_d = (loss(4000.0, 0.2 + h_d) - loss(4000.0, 0.2 - h_d)) / (2 * h_d)
    assert float(g[0]) == pytest.approx(float(fd_k), rel=1e-6)
    assert float(g[1]) == pytest.approx(float(fd_d), rel=1e-6)


def test_gradient_through_shear_and_mass_of_block():
    scene = dshaft.scenes.fcc_block(cells=(1, 1, 2), spacing=0.1, kn=1e5, ks=2e4)
    scene = dshaft.scenes.with_load(scene, "half_sine", "top", direction=(1, 0, -1),
                                    amplitude=1.0, duration=2e-3)

    def loss(params):
        r = dshaft.run(scene.with_params(**params), n_steps=100, dt=5e-5,
                       receivers={"position": [scene.n_particles - 1]})
        return jnp.sum(r.receivers["position"][-1] ** 2)

    p = {"ks": jnp.asarray(2e4), "mass": jnp.asarray(1.0)}
    g = jax.grad(loss)(p)
    for key, h in (("ks", 1.0), ("mass", 1e-5)):
        up = dict(p, **{key: p[key] + h})
        dn = dict(p, **{key: p[key] - h})
        fd = (loss(up) - loss(dn)) / (2 * h)
        assert float(g[key]) == pytest.approx(float(fd), rel=1e-5)


def test_result_fields_and_shapes():
    scene = dshaft.scenes.ball_chain(n_balls=100)
    r = dshaft.run(scene, n_steps=50, receivers={"velocity": [0, 50, 99],
                                                  "acceleration": [99]}, sample_every=5)
    assert r.times.shape == (11,)
    assert r.receivers["velocity"].shape == (11, 3, 3)
    assert r.receivers["acceleration"].shape == (11, 1, 3)
    for key in ("kinetic", "rotational", "elastic", "gravitational", "dissipated", "total"):
        assert r.energy[key].shape == (11,)
    assert r.final.position.shape == (100, 3)
    assert r.dt <= r.critical_dt


@pytest.mark.parametrize("kwargs,match", [
    ({"n_steps": 10, "duration": 1.0}, "exactly one"),
    ({}, "exactly one"),
    ({"n_steps": 10, "receivers": {"speed": [0]}}, "speed"),
    ({"n_steps": 10, "receivers": {"velocity": [500]}}, "valid indices"),
    ({"n_steps": 10, "sample_every": 0}, "sample_every"),
    ({"duration": -1.0}, "duration"),
])
def test_bad_run_arguments(kwargs, match):
    with pytest.raises(InputError, match=match):
        dshaft.run(dshaft.scenes.ball_chain(n_balls=5), **kwargs)


def test_float32_keeps_small_displacements():
    # Displacements are stored relative to the reference lattice, so float32 resolves
    # a 1e-9 m motion 100 m from the origin.
    results = {}
    for dtype in ("float64", "float32"):
        scene = dshaft.scenes.ball_chain(n_balls=100, impulse_velocity=1e-6)
        r = dshaft.run(scene, n_steps=100, receivers={"displacement": [99]}, dtype=dtype)
        assert r.receivers["displacement"].dtype == np.dtype(dtype)
        results[dtype] = np.asarray(r.receivers["displacement"])[:, 0, 2]
    scale = np.abs(results["float64"]).max()
    assert scale > 1e-8
    assert np.allclose(results["float32"], results["float64"], rtol=0, atol=1e-5 * scale)


def test_constant_end_load_stretches_chain_by_n_over_k():
    # A chain fixed at ball 0, pulled at the top by F: every bond carries F, so the
    # top moves (n - 1) F / k at equilibrium.
    n, k, force = 10, 4000.0, 25.0
    scene = dshaft.scenes.ball_chain(n_balls=n, kn=k, restitution=1.0, impulse_velocity=0.0)
    scene = dshaft.scenes.with_load(scene, "constant", [n - 1], direction=(0, 0, 1),
                                    amplitude=force)
    relaxed = dshaft.relax(scene, method="adaptive", tol=1e-10)
    assert relaxed.position[n - 1, 2] - (n - 1) == pytest.approx((n - 1) * force / k, rel=1e-8)
    # Dynamically, the load's work equals the energy stored plus kinetic (undamped).
    r = dshaft.run(scene, duration=2.0)
    total = np.asarray(r.energy["total"])
    assert np.max(np.abs(total)) < 1e-3 * float(np.max(r.energy["external"]))


def test_ctrl_c_keeps_the_samples_recorded_so_far(tmp_path, monkeypatch):
    scene = dshaft.scenes.fcc_block(cells=(6, 6, 6), spacing=0.1, kn=1e6)
    rng = np.random.default_rng(0)
    scene = scene.with_state(scene.state._replace(
        velocity=rng.normal(0, 0.01, (scene.n_particles, 3))))
    real = driver.compiled_rollout
    calls = {"n": 0}

    def interrupt_on_third(*args):
        fn = real(*args)

        def wrapped(*a):
            calls["n"] += 1
            if calls["n"] == 3:
                raise KeyboardInterrupt
            return fn(*a)

        return wrapped

    monkeypatch.setattr(driver, "compiled_rollout", interrupt_on_third)
    out = tmp_path / "partial.h5"
    r = dshaft.run(scene, n_steps=30000, receivers={"velocity": [0]}, output=out,
                   sample_every=1)
    assert r.interrupted
    chunks = driver._host_chunks(30000, scene.n_particles, 1)
    assert len(chunks) >= 3
    assert len(r.times) == 1 + chunks[0] + chunks[1]
    back = dshaft.load(out)
    assert back.interrupted and len(back.times) == len(r.times)


def test_energy_balance_closes_with_damping_at_second_order():
    errors = []
    for safety in (0.1, 0.05):
        r = dshaft.run(dshaft.scenes.ball_chain(restitution=0.3), duration=8.0,
                       safety=safety, sample_every=1)
        total = np.asarray(r.energy["total"])
        assert float(r.energy["dissipated"][-1]) > 0.9 * float(total[0])
        errors.append(np.max(np.abs(total - total[0])) / total[0])
    assert errors[0] < 1e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)
    # Prescribed motion against damped, sheared bonds: load work = stored + dissipated.
    block = dshaft.scenes.fcc_block(cells=(2, 2, 2), spacing=0.1, kn=1e6, ks=2e5,
                                    restitution=0.5, fixed="bottom")
    block = dshaft.scenes.with_load(block, "velocity", "top", direction=(0, 0, 1),
                                    amplitude=0.01)
    r = dshaft.run(block, n_steps=3000)
    assert np.max(np.abs(np.asarray(r.energy["total"]))) < 1e-3 * float(r.energy["external"][-1])


def test_run_compiles_once_for_new_parameter_values():
    scene = dshaft.scenes.ball_chain(n_balls=16)
    dshaft.run(scene, n_steps=40, dt=1e-3, receivers={"velocity": [3]}, sample_every=1)
    sim = make_simulator(scene.config, scene.params)
    observe = driver.observer(sim, scene.config, (("velocity", (3,)),), energy.TERMS)
    roll = driver.compiled_rollout(sim, observe, 40, 1)
    assert roll.traces == 1
    for kn in (3000.0, 5000.0):
        dshaft.run(scene.with_params(kn=kn, mass=2.0), n_steps=40, dt=1e-3,
                   receivers={"velocity": [3]}, sample_every=1)
    assert roll.traces == 1


def test_default_sampling_is_bounded_and_energy_only_when_asked():
    scene = dshaft.scenes.ball_chain(n_balls=16)
    r = dshaft.run(scene, n_steps=1000, dt=1e-3, receivers={"velocity": [3]})
    assert driver.DEFAULT_SAMPLES == 100 and len(r.times) == 1 + 100
    assert float(r.times[-1]) == pytest.approx(1.0)
    every = dshaft.run(scene, n_steps=1000, dt=1e-3, receivers={"velocity": [3]},
                       sample_every=1)
    np.testing.assert_allclose(r.receivers["velocity"], every.receivers["velocity"][::10],
                               rtol=1e-12, atol=1e-15)
    # Steps the samples do not divide: the run still ends at its last step.
    odd = dshaft.run(scene, n_steps=995, dt=1e-3, receivers={"velocity": [3]})
    assert len(odd.times) == 1 + 99 + 1 and odd.summary["n_steps"] == 995
    assert float(odd.times[-2]) == pytest.approx(0.990) and float(
        odd.times[-1]) == pytest.approx(0.995)
    np.testing.assert_allclose(odd.receivers["velocity"][:-1],
                               every.receivers["velocity"][:991:10], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(odd.receivers["velocity"][-1],
                               every.receivers["velocity"][995], rtol=1e-12, atol=1e-15)
    few = dshaft.run(scene, n_steps=30, dt=1e-3)
    assert len(few.times) == 31  # short runs still record every step
    only = dshaft.run(scene, n_steps=30, dt=1e-3, energy=["kinetic"])
    assert list(only.energy) == ["kinetic"] and "energy_drift" not in only.summary
    np.testing.assert_allclose(only.energy["kinetic"], few.energy["kinetic"], rtol=1e-12)
    assert dshaft.run(scene, n_steps=30, dt=1e-3, energy=False).energy == {}
    with pytest.raises(InputError, match="energy term"):
        dshaft.run(scene, n_steps=30, dt=1e-3, energy=["heat"])
