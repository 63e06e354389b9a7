"""The one Verlet integrator on its two state layouts: packed against flat, jit
against eager, compiled once."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dshaft import scenes
from dshaft.lattice import sublattice
from dshaft.mechanics.config import initial_state
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import make_simulator
from dshaft.rollout import rollout
from dshaft.scene import Scene


def with_hole(scene):
    """The block without the nodes of one corner region: a lattice that is not a
    full block (index tables and an occupancy mask, not the compact reshape)."""
    cfg = scene.config
    ref = cfg.reference
    keep = ~np.all(ref < ref.min(0) + 0.6 * (ref.max(0) - ref.min(0)), axis=1)
    index = np.full(len(ref), -1)
    index[keep] = np.arange(keep.sum())
    both = keep[cfg.bond_i] & keep[cfg.bond_j]
    new = dataclasses.replace(
        cfg, reference=ref[keep], radius=cfg.radius[keep], fixed=cfg.fixed[keep],
        bond_i=index[cfg.bond_i[both]], bond_j=index[cfg.bond_j[both]],
        bond_vector=cfg.bond_vector[both])
    return Scene(new, scene.params, initial_state(int(keep.sum()), int(both.sum())))


def loaded_block(hole, per_particle_mass):
    """A damped block under gravity, a pulse, a prescribed velocity and a fixed base."""
    scene = scenes.fcc_block(cells=(3, 4, 4), spacing=0.05, kn=1e7, restitution=0.5,
                             gravity=9.81, fixed="bottom")
    if hole:
        scene = with_hole(scene)
    n = scene.n_particles
    scene = scenes.with_load(scene, "half_sine", "top", direction=(0.3, 0, -1),
                             amplitude=50.0, duration=4e-4)
    scene = scenes.with_load(scene, "velocity", [n - 1], direction=(1, 0, 0),
                             amplitude=0.01)
    if per_particle_mass:
        scene = scene.with_params(mass=np.linspace(0.8, 1.2, n) * float(
            scene.params["mass"]))
    rng = np.random.default_rng(5)
    return scene.with_state(scene.state._replace(velocity=rng.normal(0, 0.05, (n, 3))))


@functools.cache
def _rollouts(hole, per_particle_mass):
    """(the ``loaded_block``, its final state after 3 x 40 steps on each loop, the
    packed loop's own carry at the end): one compile per loop, shared by the tests of
    this module (the runs are compile-bound)."""
    scene = loaded_block(hole, per_particle_mass)
    packed = make_simulator(scene.config, scene.params)
    flat = make_simulator(scene.config, scene.params, "stencil")
    generic = make_simulator(scene.config, scene.params, "generic")
    assert packed.backend.loop == "packed" and generic.backend.loop == "flat"
    params, state = prepare(scene, jnp.float64, packed)
    dt = jnp.asarray(2e-6)

    def observe(p, s):
        return s.time

    finals, inner = {}, None
    for name, sim in (("packed", packed), ("flat", flat), ("generic", generic)):
        final, _, carry = jax.jit(lambda s, sim=sim: rollout(
            sim, observe, params, s, 3, 40, dt, keep_inner=True))(state)
        finals[name] = final
        inner = carry if name == "packed" else inner
    return scene, finals, inner


@pytest.mark.parametrize("hole,per_particle_mass", [(False, False), (True, True)])
def test_packed_loop_matches_the_flat_loop(hole, per_particle_mass):
    scene, finals, _ = _rollouts(hole, per_particle_mass)
    assert sublattice.layout(scene.config).compact is not hole
    ref = finals["generic"]
    for name in ("packed", "flat"):
        for field in ("displacement", "velocity", "force", "damping_force"):
            a, b = getattr(finals[name], field), getattr(ref, field)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * float(jnp.abs(b).max()))
        for field in ("time", "dissipated", "external_work"):
            np.testing.assert_allclose(getattr(finals[name], field), getattr(ref, field),
                                       rtol=1e-10)
    assert float(ref.external_work) != 0 and float(ref.dissipated) > 0


def test_empty_sites_of_a_partial_lattice_stay_at_rest():
    # The packed loop's own carry (sub-lattice arrays) after the 120 steps of
    # test_packed_loop_matches_the_flat_loop[True-True] (shared: one compile).
    scene, _, inner = _rollouts(True, True)  # (hole, per-particle mass)
    empty = sublattice.layout(scene.config).occupancy == 0
    assert empty.any()
    moved = False
    for field in (inner.displacement, inner.velocity, inner.force):
        for b in range(4):
            for c in range(3):
                values = np.asarray(field[b][c])
                assert np.all(values[empty[b]] == 0.0)
                moved = moved or bool(np.any(values[~empty[b]] != 0.0))
    assert moved


def test_gradient_through_the_packed_loop_matches_the_generic_loop():
    scene = scenes.fcc_block(cells=(2, 2, 3), spacing=0.1, kn=1e6, fixed="bottom")
    scene = scenes.with_load(scene, "half_sine", "top", amplitude=1.0, duration=2e-3)
    dt = jnp.asarray(5e-5)

    def value_and_grad(kernel):
        sim = make_simulator(scene.config, scene.params, kernel)
        params, state = prepare(scene, jnp.float64, sim)

        def loss(kn):
            s, _ = rollout(sim, lambda p, x: x.time, dict(params, kn=kn), state, 2, 30, dt)
            return jnp.sum(s.displacement**2)

        return jax.value_and_grad(loss)(params["kn"])

    fast, slow = value_and_grad("auto"), value_and_grad("generic")
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-9)


def test_jit_matches_eager_with_rotations_and_compiles_once():
    scene = scenes.fcc_block(cells=(1, 1, 2), spacing=0.1, kn=1e5, ks=1e4)
    sim = make_simulator(scene.config, scene.params)
    assert scene.config.rotations and sim.backend.kernel == "generic"
    params, state = prepare(scene, jnp.float64, sim)
    state = state._replace(angular_velocity=jnp.ones_like(state.angular_velocity))
    eager = state
    with jax.disable_jit():
        for _ in range(3):
            eager = sim.step(params, eager, 1e-4)
    traces = []

    def counted(p, s, dt):
        traces.append(1)
        return sim.step(p, s, dt)

    jitted = jax.jit(counted)
    s = state
    for _ in range(3):
        s = jitted(params, s, 1e-4)
    np.testing.assert_allclose(eager.displacement, s.displacement, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(eager.angular_velocity, s.angular_velocity, rtol=1e-12)
    assert float(jnp.abs(s.displacement).max()) > 0
    # Same layout, new numbers: no new trace.
    p2, s2 = prepare(scene.with_params(kn=2e5), jnp.float64, sim)
    jitted(p2, s2, 1e-4)
    assert len(traces) == 1
