"""Unbonded contact laws: Hertz normal force and contact time, Mindlin-Deresiewicz
tangential history against its closed-form curves (Johnson 1985, ch. 7), linear
restitution (seed 5.28), energy balance, grad against finite differences, jit
against eager."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.contacts import hertz, validation
from dshaft.contacts.kinematics import PairGeometry
from dshaft.scene import MechConfig, Scene
from dshaft.scenes import _initial_state, _params

RADIUS, DENSITY, YOUNGS, POISSON = 0.01, 2500.0, 7e10, 0.22
MASS = DENSITY * 4.0 / 3.0 * np.pi * RADIUS**3


def _geometry(overlap, v_rel, dtype=jnp.float64):
    return PairGeometry(
        jnp.asarray([0.0, 0.0, 1.0], dtype),
        jnp.asarray(overlap, dtype),
        jnp.asarray(v_rel, dtype),
        jnp.asarray(RADIUS, dtype),
        jnp.asarray(RADIUS, dtype),
        jnp.asarray(0.5 * MASS, dtype),
    )


def _hertz_params(damping=0.0):
    return {"youngs": YOUNGS, "poisson": POISSON, "damping": damping}


def test_hertz_normal_force_energy_and_stiffness():
    e_star = YOUNGS / (2 * (1 - POISSON**2))
    r_star = RADIUS / 2
    for delta in (1e-8, 1e-6, 3e-5):
        g = _geometry(delta, [0.0, 0.0, 0.0])
        force, _, _, diss, energy = hertz.pair(
            _hertz_params(), g, {}, 1e-7, None, False
        )
        expected = 4 / 3 * e_star * np.sqrt(r_star) * delta**1.5
        assert float(-force[2]) == pytest.approx(expected, rel=1e-12)
        assert float(energy) == pytest.approx(
            8 / 15 * e_star * np.sqrt(r_star) * delta**2.5, rel=1e-12
        )
        assert float(diss) == 0.0

    def normal(delta):
        return -hertz.pair(
            _hertz_params(), _geometry(delta, [0.0] * 3), {}, 1e-7, None, False
        )[0][2]

    delta = 2e-6
    assert float(jax.grad(normal)(delta)) == pytest.approx(
        2 * e_star * np.sqrt(r_star * delta), rel=1e-12
    )
    assert np.isfinite(float(jax.grad(normal)(0.0)))


def test_hertz_contact_time_matches_theory():
    measured, theory = validation.measure_hertz_contact_time(fast=True)
    # t_c = 2.868 (m*^2/(R* E*^2 v))^(1/5); 2.868 is rounded (8e-5).
    assert abs(measured / theory - 1) < 5e-4


# --- Mindlin-Deresiewicz --------------------------------------------------------


def _drive(path, friction, delta=1e-5, dtype=jnp.float64, overlaps=None):
    """Drive the kernel along tangential displacements ``path`` (m) along x.

    Returns (tangential force (n, 3) N, dissipated (n,) J, tangential stored energy
    (n,) J: the Hertz normal energy, 8/15 E* sqrt(R*) delta^(5/2), taken off)."""
    dt = 1e-7
    increments = jnp.diff(jnp.asarray(path, dtype))
    overlaps = (
        jnp.full(increments.shape, delta, dtype)
        if overlaps is None
        else (jnp.asarray(overlaps, dtype))
    )

    def step(hist, inputs):
        inc, overlap = inputs
        g = _geometry(overlap, jnp.stack([inc / dt, 0.0 * inc, 0.0 * inc]), dtype)
        _, tangential, hist, diss, energy = hertz.pair(
            _hertz_params(), g, hist, jnp.asarray(dt, dtype), friction, True
        )
        return hist, (tangential, diss, energy)

    hist = hertz.init_history((), dtype)
    _, (force, diss, energy) = jax.lax.scan(step, hist, (increments, overlaps))
    e_star, _ = hertz.effective_moduli(YOUNGS, POISSON)
    normal = (
        8 / 15 * e_star * np.sqrt(RADIUS / 2) * np.asarray(overlaps, np.float64) ** 2.5
    )
    return (
        np.asarray(force, np.float64),
        np.asarray(diss, np.float64),
        np.asarray(energy, np.float64) - normal,
    )


def _md_constants(friction, delta=1e-5):
    e_star, s = hertz.effective_moduli(YOUNGS, POISSON)
    a = np.sqrt(RADIUS / 2 * delta)
    normal = 4 / 3 * e_star * a * delta
    return friction * normal, 3 * friction * normal * s / (16 * a), a, s


@pytest.mark.parametrize("amplitude", [0.3, 0.8])
def test_md_loading_unloading_reloading_follow_closed_form(precision, amplitude):
    """0 -> +A -> -A -> +A; each branch against the PHYSICS.md formula, written
    as delta_t(T) and evaluated at the kernel's T."""
    dtype = jnp.float64 if precision == "float64" else jnp.float32
    friction, n = 0.5, 200
    limit, slide, a, s = _md_constants(friction)
    top = amplitude * slide
    path = np.concatenate(
        [
            np.linspace(0, top, n + 1),
            np.linspace(top, -top, 2 * n + 1)[1:],
            np.linspace(-top, top, 2 * n + 1)[1:],
        ]
    )
    force, diss, _ = _drive(path, friction, dtype=dtype)
    t = force[:, 0]
    x = path[1:]
    peak = limit * (1 - (1 - amplitude) ** 1.5)
    loading = slide * (1 - (1 - t[:n] / limit) ** (2 / 3))
    unloading = slide * (
        2 * (1 - (peak - t[n : 3 * n]) / (2 * limit)) ** (2 / 3)
        - (1 - peak / limit) ** (2 / 3)
        - 1
    )
    reloading = -slide * (
        2 * (1 - (peak + t[3 * n :]) / (2 * limit)) ** (2 / 3)
        - (1 - peak / limit) ** (2 / 3)
        - 1
    )
    tol = 1e-10 if precision == "float64" else 2e-4
    assert np.max(np.abs(loading - x[:n])) / slide < tol
    assert np.max(np.abs(unloading - x[n : 3 * n])) / slide < tol
    assert np.max(np.abs(reloading - x[3 * n :])) / slide < tol
    assert t[n - 1] == pytest.approx(peak, rel=50 * tol)
    assert t[-1] == pytest.approx(peak, rel=50 * tol)  # the loop closes
    assert np.all(np.abs(force[:, 1:]) == 0.0)
    # Initial stiffness 8 a / S (secant over the first, tiny step).
    assert t[0] / x[0] == pytest.approx(8 * a / s, rel=2 * amplitude / n + 10 * tol)
    if precision == "float64":
        # Hysteresis loss per cycle (Johnson eq. 7.62 with S for both bodies):
        # 9 f^2 N^2 S/(10 a) [1 - (1 - r)^(5/3) - (5 r/6)(1 + (1 - r)^(2/3))].
        r = peak / limit
        loop = (
            9
            * limit**2
            * s
            / (10 * a)
            * (1 - (1 - r) ** (5 / 3) - 5 * r / 6 * (1 + (1 - r) ** (2 / 3)))
        )
        assert np.sum(diss[n:]) == pytest.approx(loop, rel=1e-4)
        assert np.min(np.cumsum(diss)[n:]) > -1e-12 * loop


def test_md_full_sliding_and_energy_closure():
    friction = 0.3
    limit, slide, _, _ = _md_constants(friction)
    n = 300
    path = np.concatenate(
        [np.linspace(0, 3 * slide, n + 1), np.linspace(3 * slide, 0.0, n + 1)[1:]]
    )
    force, diss, energy = _drive(path, friction)
    t = force[:, 0]
    assert np.max(np.abs(t)) == pytest.approx(limit, rel=1e-12)
    sliding = path[1 : n + 1] > slide * 1.0001
    assert np.allclose(t[:n][sliding], limit, rtol=1e-12)
    # Unloading from full sliding: T* = fN on the k = 2 branch.
    u = 3 * slide - path[n + 1 :]
    expected = limit - 2 * limit * (1 - np.clip(1 - u / (2 * slide), 0, 1) ** 1.5)
    expected = np.maximum(expected, -limit)
    assert np.max(np.abs(t[n:] - expected)) < 1e-10 * limit
    # Work in = dissipated + stored, step by step (trapezoidal tangential work).
    work = np.sum(0.5 * (np.concatenate([[0.0], t[:-1]]) + t) * np.diff(path))
    assert np.sum(diss) + energy[-1] == pytest.approx(work, rel=1e-12)
    # Gross sliding dissipates at least f N x slip distance.
    assert np.sum(diss) > limit * (3 * slide - slide) * 0.99


def test_md_without_friction_is_no_slip_mindlin():
    _, slide, a, s = _md_constants(0.5)
    path = np.concatenate(
        [np.linspace(0, 5 * slide, 51), np.linspace(5 * slide, 0, 51)[1:]]
    )
    force, diss, energy = _drive(path, None)
    assert np.allclose(force[:, 0], 8 * a / s * path[1:], rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(diss)) < 1e-12 * np.max(energy)
    assert energy[49] == pytest.approx(0.5 * 8 * a / s * (5 * slide) ** 2, rel=1e-12)


def test_md_normal_load_change_keeps_force_then_caps():
    """Fixed tangential displacement: T stays while N grows, is capped at f N when
    N falls below |T| / f."""
    friction = 0.5
    limit, slide, _, _ = _md_constants(friction)
    path = np.concatenate([np.linspace(0, 0.5 * slide, 51), np.full(60, 0.5 * slide)])
    overlaps = np.concatenate(
        [np.full(50, 1e-5), np.linspace(1e-5, 2e-5, 30), np.linspace(2e-5, 2e-6, 30)]
    )
    force, diss, _ = _drive(path, friction, overlaps=overlaps)
    t = force[:, 0]
    assert np.allclose(t[50:80], t[49], rtol=1e-12)
    limit_end = limit * (2e-6 / 1e-5) ** 1.5
    assert t[-1] == pytest.approx(limit_end, rel=1e-12)
    assert np.all(np.isfinite(diss))


# --- whole collisions -------------------------------------------------------------


@pytest.mark.parametrize("restitution", [0.3, 0.8])
def test_linear_restitution_and_contact_time(restitution):
    measured = validation.measure_linear_restitution(True, restitution=restitution)
    assert abs(measured / restitution - 1) < 4e-3
    scene = dshaft.scenes.binary_collision(
        contact="linear", kn=1e5, restitution=restitution
    )
    zeta = float(scene.params["damping"])
    t_c = validation.linear_contact_time(1e5, MASS, zeta)
    times, overlap, _ = validation.collision_record(scene, t_c / 1000, 1.2 * t_c)
    # The force is not clipped, so the overlap returns to zero at t_c (5.28); the
    # dashpot sees the half-step velocity, a first-order phase lag (1.3e-3 at
    # t_c/400 for e = 0.3).
    assert validation.contact_end(times, overlap)[0] == pytest.approx(t_c, rel=7e-4)


def _oblique(friction=0.4, youngs=1e9, damping=0.2, tangential=0.6):
    """Two Hertz spheres, head-on speed 1 m/s plus a tangential relative speed."""
    ref = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2 * RADIUS]])
    vel = np.array([[0.0, 0.0, 0.5], [tangential, 0.0, -0.5]])
    empty = np.zeros(0, np.int64)
    config = MechConfig(
        builder="oblique",
        builder_args=(),
        reference=ref,
        radius=np.full(2, RADIUS),
        fixed=np.zeros(2, bool),
        bond_i=empty,
        bond_j=empty,
        bond_vector=np.zeros((0, 3)),
        contact="hertz",
        shear=True,
        rotations=True,
        friction=friction is not None,
    )
    params = _params(MASS, 0.0, damping=damping, friction=friction or 0.0,
                     youngs=youngs, poisson=POISSON)
    state = _initial_state(2, 0, vel, shear=False, rotations=True)
    return Scene(config, params, state)


@pytest.mark.parametrize("case", ["linear", "hertz", "oblique_md"])
def test_damped_collision_energy_balance(case):
    if case == "oblique_md":
        scene = _oblique()
        t_c = validation.hertz_contact_time_theory(RADIUS, DENSITY, 1.0, 1e9, POISSON)
    elif case == "hertz":
        scene = dshaft.scenes.binary_collision(contact="hertz", restitution=0.6)
        t_c = validation.hertz_contact_time_theory(
            RADIUS, DENSITY, 1.0, YOUNGS, POISSON
        )
    else:
        scene = dshaft.scenes.binary_collision(
            contact="linear", kn=1e5, restitution=0.4
        )
        t_c = validation.linear_contact_time(1e5, MASS, float(scene.params["damping"]))
    result = dshaft.run(scene, duration=1.5 * t_c, dt=t_c / 1000)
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


# --- gradients, jit -------------------------------------------------------------


def _central_difference(fn, x, rel_step=1e-5):
    h = rel_step * abs(x)
    return (fn(x + h) - fn(x - h)) / (2 * h)


def _rebound(scene, dt, n_steps):
    result = dshaft.run(scene, n_steps=n_steps, dt=dt)
    v = result.final.velocity
    return v[1, 2] - v[0, 2], result.final.position[1, 2] - result.final.position[0, 2]


def test_grad_of_hertz_rebound_matches_finite_differences():
    """d(rebound speed)/d(damping) and d(final gap)/d(youngs) against central FD."""
    base = dshaft.scenes.binary_collision(contact="hertz", restitution=0.5)
    t_c = validation.hertz_contact_time_theory(RADIUS, DENSITY, 1.0, YOUNGS, POISSON)
    dt, n_steps = t_c / 200, 260

    def outcome(damping, youngs):
        scene = base.with_params(damping=damping, youngs=youngs)
        return jnp.stack(_rebound(scene, dt, n_steps))

    zeta = float(base.params["damping"])
    jac = jax.jacrev(outcome, argnums=(0, 1))(jnp.asarray(zeta), jnp.asarray(YOUNGS))
    fd_zeta = _central_difference(lambda z: float(outcome(z, YOUNGS)[0]), zeta)
    fd_youngs = _central_difference(lambda y: float(outcome(zeta, y)[1]), YOUNGS)
    for grad, fd in ((float(jac[0][0]), fd_zeta), (float(jac[1][1]), fd_youngs)):
        assert np.isfinite(grad) and abs(grad - fd) <= 1e-5 * abs(fd), (grad, fd)


def test_grad_through_md_tangential_law():
    t_c = validation.hertz_contact_time_theory(RADIUS, DENSITY, 1.0, 1e9, POISSON)
    dt, n_steps = t_c / 200, 300

    def spin(friction, youngs):
        scene = _oblique().with_params(friction=friction, youngs=youngs)
        return dshaft.run(scene, n_steps=n_steps, dt=dt).final.angular_velocity[1, 1]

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


def test_md_kernel_jit_matches_eager():
    friction = 0.5
    _, slide, _, _ = _md_constants(friction)
    hist = hertz.init_history((), jnp.float64)
    hist = dict(
        hist,
        force=jnp.asarray([3.0, -1.0, 0.0]),
        reversal_force=jnp.asarray([5.0, 0.0, 0.0]),
        reversed=jnp.asarray(1.0),
    )
    g = _geometry(1e-5, [-0.3 * slide / 1e-7, 0.1 * slide / 1e-7, 0.2])

    def kernel(h, geom):
        return hertz.pair(_hertz_params(0.1), geom, h, 1e-7, friction, True)

    eager = kernel(hist, g)
    jitted = jax.jit(kernel)(hist, g)
    for x, y in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted)
    ):
        np.testing.assert_allclose(
            np.asarray(x), np.asarray(y), rtol=1e-13, atol=1e-300
        )
