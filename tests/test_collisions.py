"""Whole two-sphere collisions through ``dshaft.run``: the energy balance of damped
linear, Hertz and oblique Hertz-Mindlin-Deresiewicz collisions, and ``grad`` of a
collision's outcome against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.validation.reference import hertz_contact_time, linear_contact_time

RADIUS, DENSITY, YOUNGS, POISSON = 0.01, 2500.0, 7e10, 0.22
MASS = DENSITY * 4.0 / 3.0 * np.pi * RADIUS**3


@pytest.fixture
def oblique(sphere_scene):
    """Two Hertz spheres with friction 0.4, head-on speed 1 m/s plus a tangential
    relative speed of 0.6 m/s."""
    ref = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2 * RADIUS]])
    vel = np.array([[0.0, 0.0, 0.5], [0.6, 0.0, -0.5]])
    return sphere_scene(ref, vel, radius=RADIUS, contact="hertz", friction=0.4,
                        mass=MASS, damping=0.2, youngs=1e9, poisson=POISSON)


def _collision(scene, t_c):
    """1.5 contact times in steps of t_c / 1000, every step recorded: the energy
    balance's run plan, which the tangential law's gradient test shares (its central
    differences reuse the oblique run's compiled program)."""
    return dshaft.run(scene, duration=1.5 * t_c, dt=t_c / 1000, sample_every=1)


@pytest.mark.parametrize("case", ["linear", "hertz", "oblique_md"])
def test_damped_collision_energy_balance(oblique, case):
    if case == "oblique_md":
        scene = oblique
        t_c = hertz_contact_time(RADIUS, DENSITY, 1.0, 1e9, POISSON)
    elif case == "hertz":
        scene = dshaft.scenes.binary_collision(contact="hertz", restitution=0.6)
        t_c = hertz_contact_time(RADIUS, DENSITY, 1.0, YOUNGS, POISSON)
    else:
        scene = dshaft.scenes.binary_collision(
            contact="linear", kn=1e5, restitution=0.4
        )
        t_c = linear_contact_time(1e5, MASS, float(scene.params["damping"]))
    result = _collision(scene, t_c)
    e = {k: np.asarray(v) for k, v in result.energy.items()}
    e0 = e["total"][0]
    # First order in dt (the dashpot work is counted at the half-step velocity):
    # 1.8e-3 (linear), 7.9e-4 (Hertz), 6.0e-4 (oblique MD) at t_c/1000, halving with dt.
    assert np.max(np.abs(e["total"] - e0)) / e0 < 2.5e-3
    assert e["dissipated"][-1] > 0.05 * e0  # the damping did work
    assert e["elastic"][-1] == 0.0  # separated
    assert e["kinetic"][-1] + e["rotational"][-1] + e["dissipated"][
        -1
    ] == pytest.approx(e0, rel=2.5e-3)
    if case == "oblique_md":
        assert e["rotational"][-1] > 1e-3 * e0  # friction spun the spheres
        spin = np.asarray(result.final.angular_velocity)
        assert np.allclose(spin[0], spin[1], rtol=1e-9)  # equal and same sense
    else:
        assert np.all(e["rotational"] == 0.0)  # head-on: no spin


def _central_difference(fn, x, rel_step=1e-5):
    h = rel_step * abs(x)
    return (fn(x + h) - fn(x - h)) / (2 * h)


def test_grad_of_hertz_rebound_matches_finite_differences():
    """d(rebound speed)/d(damping) and d(final gap)/d(youngs) against central FD."""
    base = dshaft.scenes.binary_collision(contact="hertz", restitution=0.5)
    t_c = hertz_contact_time(RADIUS, DENSITY, 1.0, YOUNGS, POISSON)
    dt, n_steps = t_c / 200, 260

    def outcome(damping, youngs):
        scene = base.with_params(damping=damping, youngs=youngs)
        final = dshaft.run(scene, n_steps=n_steps, dt=dt, sample_every=n_steps).final
        v, z = final.velocity[:, 2], final.position[:, 2]
        return jnp.stack([v[1] - v[0], z[1] - z[0]])

    zeta = float(base.params["damping"])
    jac = jax.jacrev(outcome, argnums=(0, 1))(jnp.asarray(zeta), jnp.asarray(YOUNGS))
    fd_zeta = _central_difference(lambda z: float(outcome(z, YOUNGS)[0]), zeta)
    fd_youngs = _central_difference(lambda y: float(outcome(zeta, y)[1]), YOUNGS)
    for grad, fd in ((float(jac[0][0]), fd_zeta), (float(jac[1][1]), fd_youngs)):
        assert np.isfinite(grad) and abs(grad - fd) <= 1e-5 * abs(fd), (grad, fd)


def test_grad_through_md_tangential_law(oblique):
    t_c = hertz_contact_time(RADIUS, DENSITY, 1.0, 1e9, POISSON)

    def spin(friction, youngs):
        scene = oblique.with_params(friction=friction, youngs=youngs)
        # The run of test_damped_collision_energy_balance[oblique_md] (one compiled
        # run for the central differences).
        return _collision(scene, t_c).final.angular_velocity[1, 1]

    f0, y0 = 0.4, 1e9
    g_f, g_y = jax.grad(spin, argnums=(0, 1))(jnp.asarray(f0), jnp.asarray(y0))
    fd_f = _central_difference(
        lambda f: float(spin(jnp.asarray(f), jnp.asarray(y0))), f0
    )
    fd_y = _central_difference(
        lambda y: float(spin(jnp.asarray(f0), jnp.asarray(y))), y0
    )
    assert abs(float(g_f) - fd_f) <= 1e-5 * abs(fd_f), (g_f, fd_f)
    assert abs(float(g_y) - fd_y) <= 1e-4 * abs(fd_y), (g_y, fd_y)
