"""The dense-slot unbonded contact driver (``dshaft.contacts.unbonded``): forces
against a brute-force double loop, jit against eager, contact history across
neighbour-list rebuilds, and an overflowing list recovered by ``dshaft.run`` with
results identical to a large allocation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import neighbors
from dshaft.contacts import unbonded

RADIUS = 0.01
MASS = 2500.0 * 4.0 / 3.0 * np.pi * RADIUS**3


@pytest.fixture
def spheres(sphere_scene):
    """``spheres(reference, velocity=None, **options)``: equal glass-like spheres,
    Hertz contacts with friction 0.5 unless ``options`` say otherwise."""

    def make(reference, velocity=None, *, contact="hertz", friction=0.5, youngs=1e8,
             damping=0.3, **options):
        return sphere_scene(reference, velocity, radius=RADIUS, contact=contact,
                            friction=friction, mass=MASS, kn=1e3, damping=damping,
                            youngs=youngs, poisson=0.25, **options)

    return make


def _pile(spheres, capacity=0):
    """Six spheres dropped in a loose column onto a fixed 2 x 2 base: they crowd."""
    base = [[x, y, 0.0] for x in (0, 2 * RADIUS) for y in (0, 2 * RADIUS)]
    rng = np.random.default_rng(0)
    drop = [
        [
            RADIUS * (1 + 0.3 * rng.standard_normal()),
            RADIUS * (1 + 0.3 * rng.standard_normal()),
            RADIUS * (2.2 + 2.6 * k),
        ]
        for k in range(6)
    ]
    fixed = np.arange(10) < 4
    return spheres(np.array(base + drop), fixed=fixed, gravity=9.81, capacity=capacity)


def _brute_force_linear(scene, pos, vel):
    """Linear spring-dashpot contact forces by a plain double loop over all pairs."""
    config, p = scene.config, scene.params
    n = config.n_particles
    bonded = {(int(i), int(j)) for i, j in zip(config.bond_i, config.bond_j)}
    force = np.zeros((n, 3))
    energy = 0.0
    for i in range(n):
        for j in range(n):
            if i == j or (i, j) in bonded or (j, i) in bonded:
                continue
            sep = pos[j] - pos[i]
            dist = np.linalg.norm(sep)
            overlap = config.radius[i] + config.radius[j] - dist
            if overlap <= 0:
                continue
            normal = sep / dist
            c = 2 * float(p["damping"]) * np.sqrt(0.5 * MASS * float(p["kn"]))
            magnitude = float(p["kn"]) * overlap - c * np.dot(vel[j] - vel[i], normal)
            force[i] -= magnitude * normal
            energy += 0.25 * float(p["kn"]) * overlap**2
    return force, energy


def test_contact_forces_match_brute_force_and_jit_matches_eager(spheres):
    rng = np.random.default_rng(2)
    n = 30
    pos = rng.uniform(0.0, 0.06, (n, 3))
    vel = rng.normal(0.0, 0.1, (n, 3))
    scene = spheres(pos, contact="linear", friction=None,
                    bonds=[(0, 1), (2, 5), (7, 3)])
    params = jax.tree_util.tree_map(jnp.asarray, scene.params)
    cstate = unbonded.init_contacts(scene.config, pos, jnp.float64)
    mass = jnp.full(n, MASS)

    def forces(p, v):
        return unbonded.contact_forces(
            scene.config, params, p, v, None, cstate, mass, jnp.asarray(1e-6)
        )

    eager = forces(jnp.asarray(pos), jnp.asarray(vel))
    jitted = jax.jit(forces)(jnp.asarray(pos), jnp.asarray(vel))
    reference, energy = _brute_force_linear(scene, pos, vel)
    assert np.count_nonzero(np.abs(reference).sum(1)) > 5
    np.testing.assert_allclose(np.asarray(eager[0]), reference, rtol=1e-12, atol=1e-12)
    assert float(eager[4]) == pytest.approx(energy, rel=1e-12)
    for x, y in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)
    ):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-13, atol=1e-15)


def _sliding_pair(spheres, spectator_speed: float):
    """An oblique Hertz-MD collision of spheres 1 and 2, and a sphere 0 that flies
    past (never touching: closest 2.2 R) into the list's reach of sphere 1, so that
    the rebuilt list puts partner 2 in another slot of row 1."""
    ref = np.array(
        [[-2 * RADIUS, 2.2 * RADIUS, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2 * RADIUS]]
    )
    vel = np.array([[spectator_speed, 0.0, 0.0], [0.0, 0.0, 0.5], [0.3, 0.0, -0.5]])
    return spheres(ref, vel, youngs=1e9, damping=0.1, capacity=2)


def test_contact_history_survives_rebuilds(spheres):
    dt, n_steps = 2e-6, 120  # the contact lasts ~ 190 us
    still = dshaft.run(_sliding_pair(spheres, 0.0), n_steps=n_steps, dt=dt,
                       sample_every=n_steps)
    flying = dshaft.run(_sliding_pair(spheres, 60.0), n_steps=n_steps, dt=dt,
                        sample_every=n_steps)
    assert still.summary["n_steps"] == flying.summary["n_steps"] == n_steps
    idx_still = np.asarray(
        neighbors.partner_index(still.final.state.contacts.neighbours)
    )
    idx_flying = np.asarray(
        neighbors.partner_index(flying.final.state.contacts.neighbours)
    )
    assert list(idx_still[1]) == [2, 3]
    assert list(idx_flying[1]) == [0, 2]  # rebuilt, partner 2 moved to slot 1
    history = flying.final.state.contacts.history
    assert np.max(np.abs(np.asarray(history["force"][1, 1]))) > 0.0  # in contact
    assert float(history["reversed"][1, 1]) == 1.0  # MD reversal history in play
    for name in ("position", "velocity", "angular_velocity"):
        a = np.asarray(getattr(still.final, name))[1:]
        b = np.asarray(getattr(flying.final, name))[1:]
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(np.asarray(still.final.angular_velocity))) > 1.0  # rad/s


def test_overflow_recovered_identically_to_a_large_allocation(spheres):
    dt, n_steps = 4e-5, 2500
    pile = _pile(spheres, 0)
    auto = dshaft.run(pile, n_steps=n_steps, dt=dt, sample_every=10)
    large = dshaft.run(_pile(spheres, 9), n_steps=n_steps, dt=dt, sample_every=10)
    start = unbonded.init_contacts(pile.config, pile.config.reference, jnp.float64)
    grown = auto.final.state.contacts
    assert neighbors.capacity(grown.neighbours) > neighbors.capacity(start.neighbours)
    assert not bool(neighbors.overflowed(grown.neighbours))
    # The pile did crowd: more partners within the list's reach than first allocated,
    # and the grown list holds every touching pair.
    idx = np.asarray(neighbors.partner_index(grown.neighbours))
    pos = np.asarray(auto.final.position)
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(10)
    reach = sum(neighbors.contact_cutoff(np.full(10, RADIUS)))
    assert (dist < reach).sum(1).max() > neighbors.capacity(start.neighbours)
    touching = set(map(tuple, np.argwhere(dist < 2 * RADIUS)))
    assert touching and touching <= {
        (i, int(j)) for i in range(10) for j in idx[i] if j < 10
    }
    for name in ("position", "velocity", "angular_velocity"):
        np.testing.assert_array_equal(
            np.asarray(getattr(auto.final, name)),
            np.asarray(getattr(large.final, name)),
        )
    for key in ("total", "dissipated", "elastic"):
        np.testing.assert_array_equal(
            np.asarray(auto.energy[key]), np.asarray(large.energy[key])
        )
