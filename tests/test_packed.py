"""The packed sub-lattice time loop against the per-step (N, 3) loop."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dshaft import packed, scenes, simulate, stencil
from dshaft.rollout import rollout
from dshaft.scene import Scene
from dshaft.scenes import _initial_state


def _with_hole(scene):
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
    object.__setattr__(new, "_key", None)
    return Scene(new, scene.params, _initial_state(int(keep.sum()), int(both.sum())))


def _scene(hole, per_particle_mass):
    scene = scenes.fcc_block(cells=(3, 4, 4), spacing=0.05, kn=1e7, restitution=0.5,
                             gravity=9.81, fixed="bottom")
    if hole:
        scene = _with_hole(scene)
    n = scene.n_particles
    scene = scenes.with_load(scene, "half_sine", "top", direction=(0.3, 0, -1),
                             amplitude=50.0, duration=4e-4)
    scene = scenes.with_load(scene, "velocity", [n - 1], direction=(1, 0, 0),
                             amplitude=0.01)
    if per_particle_mass:
        scene = scene.with_params(mass=np.linspace(0.8, 1.2, n) * float(
            scene.params["mass"]))
    rng = np.random.default_rng(5)
    vel = rng.normal(0, 0.05, (n, 3))
    return scene.with_state(scene.state._replace(velocity=vel))


@pytest.mark.parametrize("hole,per_particle_mass", [(False, False), (True, True)])
def test_packed_loop_matches_the_step_by_step_loop(hole, per_particle_mass):
    scene = _scene(hole, per_particle_mass)
    cfg = scene.config
    assert stencil.applicable(cfg)
    assert stencil.layout(cfg).compact is not hole
    params, state = simulate.prepare(scene, jnp.float64)
    sim = simulate.simulator(cfg)
    assert packed.applicable(cfg, params)
    dt = jnp.asarray(2e-6)

    def observe(p, s):
        return s.time

    run = jax.jit(lambda s, step: rollout(step, observe, params, s, 3, 40, dt)[0],
                  static_argnums=1)
    fast = run(state, sim.stepper)
    slow = run(state, sim.step)
    for name in ("displacement", "velocity", "force", "damping_force"):
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * float(jnp.abs(b).max()))
    for name in ("time", "dissipated", "external_work"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-10)
    assert float(slow.external_work) != 0 and float(slow.dissipated) > 0
    # Empty sites of a partial lattice carry no force and stay exactly at rest.
    from dshaft.rollout import _repeat

    stepper = sim.stepper
    inner = jax.jit(lambda s: _repeat(stepper.step, params, stepper.pack(params, s),
                                      dt, 60))(state)
    empty = stencil.layout(cfg).occupancy == 0
    assert empty.any() == hole
    for field in (inner.displacement, inner.velocity, inner.force):
        for b in range(4):
            for c in range(3):
                assert np.all(np.asarray(field[b][c])[empty[b]] == 0.0)


def test_gradient_through_the_packed_loop_matches():
    scene = scenes.fcc_block(cells=(2, 2, 3), spacing=0.1, kn=1e6, fixed="bottom")
    scene = scenes.with_load(scene, "half_sine", "top", amplitude=1.0, duration=2e-3)
    params, state = simulate.prepare(scene, jnp.float64)
    sim = simulate.simulator(scene.config)
    dt = jnp.asarray(5e-5)

    def loss(kn, step):
        s, _ = rollout(step, lambda p, x: x.time, dict(params, kn=kn), state, 2, 30, dt)
        return jnp.sum(s.displacement**2)

    fast = jax.value_and_grad(loss)(params["kn"], sim.stepper)
    slow = jax.value_and_grad(loss)(params["kn"], sim.step)
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-9)


def test_scenes_outside_the_stencil_keep_the_plain_step():
    for scene in (scenes.ball_chain(10), scenes.fcc_block(cells=(2, 2, 2), ks=1e6)):
        stepper = simulate.simulator(scene.config).stepper
        params, state = simulate.prepare(scene, jnp.float64)
        assert stepper.pack(params, state) is state
    # Per-bond stiffness: decided when traced, from the parameter shapes.
    scene = scenes.fcc_block(cells=(2, 2, 2))
    scene = scene.with_params(kn=np.full(scene.config.n_bonds, 1e7))
    params, state = simulate.prepare(scene, jnp.float64)
    assert not packed.applicable(scene.config, params)
    assert simulate.simulator(scene.config).stepper.pack(params, state) is state


def test_partial_lattice_forces_match_the_generic_law():
    # The index-table layout (not a full block) against the gather/scatter path.
    from dshaft import integrate

    scene = _scene(hole=True, per_particle_mass=True)
    cfg = scene.config
    params, state = simulate.prepare(scene, jnp.float64)
    rng = np.random.default_rng(6)
    disp = jnp.asarray(rng.normal(0, 1e-3, state.displacement.shape))
    vel = jnp.asarray(rng.normal(0, 0.3, state.displacement.shape))

    def forces(p, s, d, v):
        return integrate.compute_forces(cfg, p, d, v, None, s, 1e-5)

    fast = jax.jit(forces)(params, state, disp, vel)
    with stencil.disabled():
        slow = jax.jit(lambda *a: forces(*a))(params, state, disp, vel)
    for a, b in ((fast.force, slow.force), (fast.damping, slow.damping)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * float(jnp.abs(b).max()))
    np.testing.assert_allclose(fast.elastic, slow.elastic, rtol=1e-12)
