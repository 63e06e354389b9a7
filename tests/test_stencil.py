"""The sub-lattice stencil kernel against the generic gather/scatter bond law."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dshaft import scenes
from dshaft._util import cast
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import make_simulator
from tests.test_integrator import loaded_block


def _forces(scene, disp, vel, kernel):
    """Forces and stored bond energy at (disp, vel) with ``kernel``."""
    sim = make_simulator(scene.config, scene.params, kernel)
    params = cast(scene.params, jnp.float64)
    state = cast(scene.state, jnp.float64)

    @jax.jit
    def run(p, s, d, v):
        f = sim.forces(p, s, d, v, None, jnp.asarray(1e-5))
        # (the stencil leaves the bonds' energy to ``energies``; generic stores it)
        stored = s._replace(displacement=d, elastic=f.elastic)
        return f, sim.energies(p, stored, ("elastic",))["elastic"]

    return run(params, state, disp, vel)


def _random(scene, seed):
    rng = np.random.default_rng(seed)
    shape = scene.state.displacement.shape
    return jnp.asarray(rng.normal(0, 1e-3, shape)), jnp.asarray(rng.normal(0, 0.3, shape))


def _assert_same(fast, slow):
    (f, e), (g, h) = fast, slow
    scale = float(jnp.abs(g.force).max())
    np.testing.assert_allclose(f.force, g.force, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(e, h, rtol=1e-12)
    assert float(h) > 0
    assert (f.damping is None) == (g.damping is None)
    if g.damping is not None:
        np.testing.assert_allclose(f.damping, g.damping, rtol=0,
                                   atol=1e-12 * float(jnp.abs(g.damping).max()))


@pytest.mark.parametrize("kwargs", [
    dict(cells=(3, 4, 5)),
    dict(cells=(4, 2, 4), periodic=(True, False, True), restitution=0.4),
    dict(cells=(2, 2, 3), periodic=(True, True, True), restitution=0.7),
    dict(cells=(3, 3, 2), fixed="bottom", restitution=0.5),
])
def test_stencil_matches_generic(kwargs):
    scene = scenes.fcc_block(spacing=0.05, kn=1e7, **kwargs)
    disp, vel = _random(scene, 1)
    _assert_same(_forces(scene, disp, vel, "stencil"), _forces(scene, disp, vel, "generic"))


def test_per_particle_mass_matches_generic():
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=0.05, kn=1e7, restitution=0.5)
    mass = np.linspace(0.5, 2.0, scene.n_particles) * float(scene.params["mass"])
    scene = scene.with_params(mass=mass)
    disp, vel = _random(scene, 2)
    _assert_same(_forces(scene, disp, vel, "stencil"), _forces(scene, disp, vel, "generic"))


def test_partial_lattice_forces_match_the_generic_law():
    # The index-table layout (not a full block) against the gather/scatter path.
    scene = loaded_block(hole=True, per_particle_mass=True)
    disp, vel = _random(scene, 6)
    _assert_same(_forces(scene, disp, vel, "stencil"), _forces(scene, disp, vel, "generic"))


def test_packed_step_has_no_scatter():
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=0.05, kn=1e7)
    for kernel, scatter in (("auto", False), ("generic", True)):
        sim = make_simulator(scene.config, scene.params, kernel)
        params, state = prepare(scene, jnp.float64, sim)
        inner = sim.pack(params, state)
        text = jax.jit(sim.step).lower(params, inner, jnp.asarray(1e-6)).as_text()
        assert ("scatter" in text) == scatter


# Each case compiles the stencil's reverse pass for ~14 s whatever the block's size.
# The open block is slow: the mixed case that stays has an open axis (y) beside the
# periodic ones, and the hand-written VJP on an open block is checked in the default
# suite against central differences (tests/test_heterogeneous.py::test_gradient_of_a_
# misfit_matches_differences_and_the_generic_path[block-1.0]) and against the generic
# loop (tests/test_integrator.py::test_gradient_through_the_packed_loop_matches_the_
# generic_loop).
@pytest.mark.parametrize("periodic", [
    pytest.param((False, False, False), marks=pytest.mark.slow), (True, False, True)])
def test_spring_reverse_pass_matches_generic(periodic):
    # The springs-only kernel has a hand-written VJP; it must agree with autodiff
    # of the generic bond law, for kn and for the displacements.
    scene = scenes.fcc_block(cells=(4, 2, 4), spacing=0.05, kn=1e7, periodic=periodic)
    assert not scene.config.dashpots
    rng = np.random.default_rng(4)
    disp = jnp.asarray(rng.normal(0, 1e-3, scene.state.displacement.shape))
    weight = jnp.asarray(rng.normal(0, 1, disp.shape))
    params = cast(scene.params, jnp.float64)
    state = cast(scene.state, jnp.float64)

    def grads(kernel):
        sim = make_simulator(scene.config, scene.params, kernel)

        def loss(kn, d):
            p = dict(params, kn=kn)
            f = sim.forces(p, state, d, d, None, 1e-5)
            stored = state._replace(displacement=d, elastic=f.elastic)
            e = sim.energies(p, stored, ("elastic",))["elastic"]
            return jnp.sum(weight * f.force) + e

        return jax.jit(jax.grad(loss, (0, 1)))(params["kn"], disp)

    fast, slow = grads("stencil"), grads("generic")
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12)
    np.testing.assert_allclose(fast[1], slow[1], rtol=0,
                               atol=1e-12 * float(jnp.abs(slow[1]).max()))
