"""The lattice fast path against the generic gather/scatter bond law."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import integrate, scenes, simulate, stencil
from dshaft.simulate import _cast


def _forces(scene, disp, vel, generic):
    cfg = scene.config
    params = _cast(scene.params, jnp.float64)
    state = _cast(scene.state, jnp.float64)
    # A fresh jit per call: each traces the path selected at that moment.
    def forces(p, s, d, v):
        return integrate.compute_forces(cfg, p, d, v, None, s, 1e-5)

    fn = jax.jit(forces)
    if generic:
        with stencil.disabled():
            return fn(params, state, disp, vel)
    return fn(params, state, disp, vel)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(cells=(3, 4, 5)),
        dict(cells=(4, 2, 4), periodic=(True, False, True), restitution=0.4),
        dict(cells=(2, 2, 3), periodic=(True, True, True), restitution=0.7),
        dict(cells=(3, 3, 2), fixed="bottom", restitution=0.5),
    ],
)
def test_stencil_matches_generic(kwargs):
    scene = scenes.fcc_block(spacing=0.05, kn=1e7, **kwargs)
    assert stencil.applicable(scene.config)
    rng = np.random.default_rng(1)
    shape = scene.state.displacement.shape
    disp = jnp.asarray(rng.normal(0, 1e-3, shape))
    vel = jnp.asarray(rng.normal(0, 0.3, shape))
    fast = _forces(scene, disp, vel, generic=False)
    slow = _forces(scene, disp, vel, generic=True)
    scale = float(jnp.abs(slow.force).max())
    np.testing.assert_allclose(fast.force, slow.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(fast.elastic, slow.elastic, rtol=1e-12)
    assert (fast.damping is None) == (slow.damping is None)
    if slow.damping is not None:
        np.testing.assert_allclose(fast.damping, slow.damping, rtol=0,
                                   atol=1e-12 * float(jnp.abs(slow.damping).max()))


def test_per_particle_mass_matches_generic():
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=0.05, kn=1e7, restitution=0.5)
    n = scene.n_particles
    mass = np.linspace(0.5, 2.0, n) * float(scene.params["mass"])
    scene = scene.with_params(mass=mass)
    assert stencil.supports(scene.config, scene.params)
    rng = np.random.default_rng(2)
    disp = jnp.asarray(rng.normal(0, 1e-3, (n, 3)))
    vel = jnp.asarray(rng.normal(0, 0.3, (n, 3)))
    fast = _forces(scene, disp, vel, generic=False)
    slow = _forces(scene, disp, vel, generic=True)
    np.testing.assert_allclose(fast.force, slow.force, atol=1e-12 * float(
        jnp.abs(slow.force).max()))
    np.testing.assert_allclose(fast.damping, slow.damping, atol=1e-12 * float(
        jnp.abs(slow.damping).max()))


def test_not_applicable_where_the_law_or_lattice_differs():
    base = dict(cells=(2, 2, 2), spacing=0.05, kn=1e7)
    assert not stencil.applicable(scenes.fcc_block(orientation="111", **base).config)
    assert not stencil.applicable(scenes.fcc_block(ks=1e6, **base).config)
    assert not stencil.applicable(scenes.fcc_block(eps_max=1e-3, **base).config)
    assert not stencil.applicable(scenes.ball_stack().config)
    # A bond removed from the table: no longer the full nearest-neighbour lattice.
    import dataclasses

    cfg = scenes.fcc_block(**base).config
    cut = dataclasses.replace(cfg, bond_i=cfg.bond_i[1:], bond_j=cfg.bond_j[1:],
                              bond_vector=cfg.bond_vector[1:])
    object.__setattr__(cut, "_key", None)
    assert not stencil.applicable(cut)
    # Per-bond stiffness takes the generic path.
    scene = scenes.fcc_block(**base)
    per_bond = scene.with_params(kn=np.full(scene.config.n_bonds, 1e7))
    assert not stencil.supports(per_bond.config, per_bond.params)


def test_runs_agree_and_the_chain_takes_the_stencil():
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=0.05, kn=1e7, restitution=0.6)
    rng = np.random.default_rng(3)
    vel = rng.normal(0, 0.1, scene.state.velocity.shape)
    scene = scene.with_state(scene.state._replace(velocity=vel))
    fast = dshaft.run(scene, n_steps=200, receivers={"position": [0, 50]})
    simulate.simulator.cache_clear()
    with stencil.disabled():
        slow = dshaft.run(scene, n_steps=200, receivers={"position": [0, 50]})
    simulate.simulator.cache_clear()
    np.testing.assert_allclose(fast.final.position, slow.final.position, atol=1e-13)
    np.testing.assert_allclose(fast.energy["total"], slow.energy["total"], rtol=1e-10)
    np.testing.assert_allclose(fast.energy["dissipated"], slow.energy["dissipated"],
                               rtol=1e-10)
    assert float(fast.energy["dissipated"][-1]) > 0
    # The 1D chain is a lattice too, but not an FCC one: it keeps the generic path.
    assert not stencil.applicable(scenes.ball_chain(10).config)


def test_step_compiles_once_and_has_no_scatter():
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=0.05, kn=1e7)
    params, state = simulate.prepare(scene, jnp.float64)
    step = integrate.make_step(scene.config).step
    traces = []

    def counted(p, s, dt):
        traces.append(1)
        return step(p, s, dt)

    jitted = jax.jit(counted)
    for dt in (1e-6, 2e-6, 3e-6):
        state = jitted(params, state, jnp.asarray(dt))
    assert len(traces) == 1
    text = jax.jit(step).lower(params, state, jnp.asarray(1e-6)).as_text()
    assert "scatter" not in text
    with stencil.disabled():
        fresh = jax.jit(lambda p, s, h: step(p, s, h))  # a new trace, not the cache
        generic = fresh.lower(params, state, jnp.asarray(1e-6)).as_text()
    assert "scatter" in generic


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
def test_spring_reverse_pass_matches_generic(periodic):
    # The springs-only kernel has a hand-written VJP; it must agree with autodiff
    # of the generic bond law, for kn and for the displacements.
    scene = scenes.fcc_block(cells=(4, 2, 4), spacing=0.05, kn=1e7, periodic=periodic)
    assert not scene.config.dashpots and stencil.applicable(scene.config)
    rng = np.random.default_rng(4)
    disp = jnp.asarray(rng.normal(0, 1e-3, scene.state.displacement.shape))
    weight = jnp.asarray(rng.normal(0, 1, disp.shape))
    params = _cast(scene.params, jnp.float64)
    state = _cast(scene.state, jnp.float64)

    def loss(kn, d):
        p = dict(params, kn=kn)
        f = integrate.compute_forces(scene.config, p, d, d, None, state, 1e-5)
        return jnp.sum(weight * f.force) + f.elastic

    fast = jax.jit(jax.grad(loss, (0, 1)))(params["kn"], disp)
    with stencil.disabled():
        slow = jax.jit(jax.grad(loss, (0, 1)))(params["kn"], disp)
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12)
    np.testing.assert_allclose(fast[1], slow[1], rtol=0,
                               atol=1e-12 * float(jnp.abs(slow[1]).max()))


def test_gradient_through_a_run_matches_generic():
    scene = scenes.fcc_block(cells=(2, 2, 3), spacing=0.1, kn=1e6, fixed="bottom")
    scene = scenes.with_load(scene, "half_sine", "top", direction=(0, 0, -1),
                             amplitude=1.0, duration=2e-3)

    def loss(kn):
        res = dshaft.run(scene.with_params(kn=kn), n_steps=60, dt=5e-5,
                         receivers={"velocity": [0]}, sample_every=20)
        return jnp.sum(res.final.displacement**2) + res.energy["elastic"][-1]

    fast = jax.value_and_grad(loss)(1e6)
    simulate.simulator.cache_clear()
    with stencil.disabled():
        slow = jax.value_and_grad(loss)(1e6)
    simulate.simulator.cache_clear()
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-10)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-9)
