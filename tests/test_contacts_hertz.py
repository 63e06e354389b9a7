"""The Hertz-Mindlin-Deresiewicz law (``dshaft.contacts.hertz``), one pair at a time:
Hertz normal force, energy and stiffness, the contact time of a whole collision,
the Mindlin-Deresiewicz tangential history against its closed-form curves
(Johnson 1985, ch. 7), energy closure, jit against eager."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dshaft.contacts import hertz
from dshaft.contacts.kinematics import PairGeometry
from dshaft.validation import contacts as contact_cases

RADIUS, DENSITY, YOUNGS, POISSON = 0.01, 2500.0, 7e10, 0.22
MASS = DENSITY * 4.0 / 3.0 * np.pi * RADIUS**3


def _geometry(overlap, v_rel, dtype="float64"):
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
    # The tangent stiffness vanishes at first touch, and its derivative stays finite.
    assert float(jax.grad(normal)(0.0)) == 0.0


def test_hertz_contact_time_matches_theory(precision):
    measured, theory = contact_cases.measure_hertz_contact_time(fast=True,
                                                                dtype=precision)
    # t_c = 2.868 (m*^2/(R* E*^2 v))^(1/5); 2.868 is rounded (8e-5).
    assert abs(measured / theory - 1) < 5e-4


# --- Mindlin-Deresiewicz --------------------------------------------------------


def _drive(path, friction, delta=1e-5, dtype="float64", overlaps=None):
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
    force, diss, _ = _drive(path, friction, dtype=precision)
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
    force, _, _ = _drive(path, friction, overlaps=overlaps)
    t = force[:, 0]
    cap = limit * (overlaps / 1e-5) ** 1.5  # f N(delta)
    capped = cap < t[49]
    assert capped.sum() >= 5 and capped[-1] and not capped[:80].any()
    assert np.allclose(t[50:][~capped[50:]], t[49], rtol=1e-12)
    np.testing.assert_allclose(t[capped], cap[capped], rtol=1e-12)
    assert np.all(force[:, 1:] == 0.0)


def test_md_kernel_jit_matches_eager():
    friction = 0.5
    _, slide, _, _ = _md_constants(friction)
    hist = hertz.init_history((), "float64")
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
