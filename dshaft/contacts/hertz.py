"""Hertz-Mindlin contact with Mindlin-Deresiewicz tangential history (seed 5.21-5.25).

Normal (seed 5.21-5.23, Hertz 1882; Johnson 1985, *Contact Mechanics*, sec. 4.2):
``N_H = (4/3) E* sqrt(R*) delta^(3/2)`` with ``1/R* = 1/R_1 + 1/R_2`` and, for two
spheres of one material, ``1/E* = 2 (1 - nu^2)/E``. A Tsuji-type dashpot (Tsuji,
Tanaka & Ishida 1992) adds ``C v_approach`` with ``C = 2 zeta sqrt(m* k_t)``,
``k_t = dN_H/d delta = 2 E* a``, ``a = sqrt(R* delta)``; ``params["damping"]`` is
``zeta`` (restitution then barely depends on impact speed, which
``calibration.fit_restitution`` measures). The force is not clipped at zero.

Tangential (Mindlin & Deresiewicz 1953; Johnson 1985, sec. 7.2-7.4; PHYSICS.md sec. 2),
with ``S = (2 - nu_1)/G_1 + (2 - nu_2)/G_2 = 2 (2 - nu)/G`` and the elastic Hertz load
``N = N_H`` (the dashpot does not press the surfaces together in MD theory). The
displacement at gross sliding when loading from zero is
``delta_s = 3 f N S / (16 a) = f E* S delta / 4``. Every branch of the law is
``|T - T_r| = F_k(u) = k f N [1 - (1 - u/(k delta_s))^(3/2)]``, where ``(delta_r,
T_r)`` is the last reversal point and ``u = |delta_t - delta_r|``:

* ``k = 1``, ``T_r = 0``: loading from zero,
  ``delta_t = delta_s [1 - (1 - T/(f N))^(2/3)]``;
* ``k = 2``: unloading from a peak ``T*`` (Masing's rule),
  ``delta_t = delta_s [2 (1 - (T* - T)/(2 f N))^(2/3) - (1 - T*/(f N))^(2/3) - 1]``,
  and reloading from the trough ``T**`` mirrors it (Johnson's case 3, oscillating).

``dF_k/du`` at ``u = 0`` is ``8 a / S`` on every branch. ``|T| <= f N`` (gross sliding).
The law is advanced incrementally so that it stays meaningful while ``N`` changes:
the stored force offset ``s = |T_old - T_r|`` is turned into its equivalent
displacement ``u = F_k^-1(s)`` at the *current* ``N`` and ``a``, extended by this
step's tangential displacement ``v_t dt`` and mapped back with ``F_k``. At constant
``N`` this is exactly the closed-form curve (the tests check it against the formulas
above); when only ``N`` changes the tangential force is kept (Mindlin's result for
varying normal load without slip), capped at the new ``f N``. A reversal is the step
whose displacement increment points against ``T_old - T_r``; only the last reversal
is remembered (a reloading that passes the previous peak stays on the ``k = 2``
branch until it slides rather than rejoining the virgin curve).

``friction`` None (scene without friction): ``f -> inf`` limit, no slip at all, the
incremental Mindlin spring ``dT = (8 a / S) d delta_t`` (no dissipation).

Energy: the tangential stored energy is reported as ``|T|^2 / (2 k_0)``,
``k_0 = 8 a / S``; the dissipated work of a step is the tangential work
``(T_old + T_new)/2 . d delta_t`` minus the change of that stored energy (micro-slip
hysteresis and gross sliding together), so the energy balance closes. Over a closed
cycle at constant ``N`` this equals Johnson's hysteresis loss (eq. 7.62), which the
tests check.

Sign convention (``kinematics``): forces are those on particle i; ``v_rel`` is j's
contact point relative to i's, so the tangential force on i points along the
accumulated relative displacement.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dshaft._util import concrete
from dshaft.contacts.kinematics import safe_norm
from dshaft.contacts.law import ContactLaw
from dshaft.params import Param

PARAMS = (
    Param("youngs", "Pa", 0.0, "Young's modulus E of the spheres (seed eq. 5.22)"),
    Param("poisson", "1", 0.0, "Poisson ratio nu of the spheres"),
    Param("damping", "1", 0.0, "damping ratio zeta of the Tsuji dashpot",
          enables="dashpots"),
    Param("friction", "1", 0.0, "Coulomb friction coefficient f"),
)


def _safe_sqrt(x):
    """sqrt(x) for x >= 0 with a zero (not infinite) gradient at x = 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def _safe_divide(num, den):
    """num / den where den > 0, else 0, with finite gradients (double where)."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def _one_minus_power(x, p):
    """``1 - (1 - x)^p`` for x in [0, 1] (clamped), accurate for small x.

    Written as ``-expm1(p log1p(-x))`` so that float32 keeps the initial slope
    ``p x``; at x >= 1 it is 1 with a zero gradient (the double-where trick keeps the
    infinite derivative of ``(1 - x)^(2/3)`` at x = 1 out of the graph).
    """
    x = jnp.clip(x, 0.0, 1.0)
    inside = x < 1.0
    safe_x = jnp.where(inside, x, 0.0)
    return jnp.where(inside, -jnp.expm1(p * jnp.log1p(-safe_x)), 1.0)


def effective_moduli(youngs, poisson):
    """(E*, S) for two spheres of one material: 1/E* = 2(1-nu^2)/E, S = 2(2-nu)/G.

    Pa and 1/Pa; ``G = E / (2 (1 + nu))``.
    """
    shear_modulus = youngs / (2.0 * (1.0 + poisson))
    e_star = youngs / (2.0 * (1.0 - poisson**2))
    compliance = 2.0 * (2.0 - poisson) / shear_modulus
    return e_star, compliance


def mindlin_branch_force(u, k, limit, slide_displacement):
    """``F_k(u) = k f N [1 - (1 - u/(k delta_s))^(3/2)]``, N; saturates at ``k f N``.

    ``u`` (m) displacement from the reversal point, ``k`` 1 (virgin) or 2 (Masing),
    ``limit = f N`` (N), ``slide_displacement = delta_s`` (m).
    """
    x = _safe_divide(u, k * slide_displacement)
    x = jnp.where(slide_displacement > 0, x, 1.0)
    return k * limit * _one_minus_power(x, 1.5)


def mindlin_branch_displacement(s, k, limit, slide_displacement):
    """Inverse of ``mindlin_branch_force``: ``u = k delta_s [1 - (1 - s/(k f N))^(2/3)]``."""
    x = _safe_divide(s, k * limit)
    x = jnp.where(limit > 0, x, 1.0)
    return k * slide_displacement * _one_minus_power(x, 2.0 / 3.0)


def init_history(shape, dtype):
    """Per-slot history, arrays of ``shape + (...)``.

    force: (3,) tangential force on i, N. reversal_force: (3,) force at the last
    reversal ``T_r``, N. reversed: () 0 until the first reversal (virgin branch k = 1),
    then 1 (k = 2). energy: () tangential stored energy reported last step, J.
    All zero means a fresh contact.
    """
    return {
        "force": jnp.zeros(shape + (3,), dtype),
        "reversal_force": jnp.zeros(shape + (3,), dtype),
        "reversed": jnp.zeros(shape, dtype),
        "energy": jnp.zeros(shape, dtype),
    }


def _tangent(vec, n):
    return vec - jnp.dot(vec, n) * n


def mindlin_deresiewicz(
    history,
    increment,
    n,
    contact_radius,
    normal_load,
    e_star,
    compliance,
    delta,
    friction,
):
    """One tangential step of the MD law (see the module docstring).

    ``increment`` (3,) tangential displacement of this step, m; ``n`` (3,) normal;
    ``contact_radius`` a (m); ``normal_load`` N_H (N); ``delta`` overlap (m).
    Returns (T_new (3,) N, new history, dissipated J, stored energy J).
    """
    k0 = 8.0 * contact_radius / compliance
    force_old = _tangent(history["force"], n)
    if friction is None:
        force_new = force_old + k0 * increment
        new_history = dict(history, force=force_new)
    else:
        limit = friction * normal_load
        slide = friction * e_star * compliance * delta / 4.0
        reversal = _tangent(history["reversal_force"], n)
        offset = force_old - reversal
        turned = jnp.dot(increment, offset) < 0
        reversal = jnp.where(turned, force_old, reversal)
        offset = jnp.where(turned, 0.0, offset)
        reversed_flag = jnp.where(turned, 1.0, history["reversed"])
        k = 1.0 + reversed_flag
        s_old = safe_norm(offset)
        u_old = mindlin_branch_displacement(s_old, k, limit, slide)
        u_vec = u_old * _safe_divide(offset, s_old[None]) + increment
        u_new = safe_norm(u_vec)
        s_new = mindlin_branch_force(u_new, k, limit, slide)
        trial = reversal + s_new * _safe_divide(u_vec, u_new[None])
        magnitude = safe_norm(trial)
        scale = jnp.where(magnitude > limit, _safe_divide(limit, magnitude), 1.0)
        force_new = trial * scale
        new_history = dict(
            history, force=force_new, reversal_force=reversal, reversed=reversed_flag
        )
    stored = _safe_divide(jnp.dot(force_new, force_new), 2.0 * k0)
    work = 0.5 * jnp.dot(force_old + force_new, increment)
    dissipated = work - (stored - history["energy"])
    new_history["energy"] = stored
    return force_new, new_history, dissipated, stored


def pair(params, geom, history, dt, friction, shear_on):
    """Force on i (3,), tangential force on i (3,), new history, dissipated J, stored J.

    ``geom`` is a ``kinematics.PairGeometry``; ``dt`` s; ``friction`` the Coulomb
    coefficient or None (no slip); ``shear_on`` compiles the tangential law in.
    """
    e_star, compliance = effective_moduli(params["youngs"], params["poisson"])
    r_star = geom.radius_i * geom.radius_j / (geom.radius_i + geom.radius_j)
    delta = jnp.maximum(geom.overlap, 0.0)
    a = _safe_sqrt(r_star * delta)
    # Hertz (5.21): N_H = (4/3) E* a delta = (4/3) E* sqrt(R*) delta^(3/2).
    elastic = (4.0 / 3.0) * e_star * a * delta
    k_tangent = 2.0 * e_star * a
    approach = -jnp.dot(geom.v_rel, geom.n)
    c = 2.0 * params["damping"] * _safe_sqrt(geom.reduced_mass * k_tangent)
    normal = elastic + c * approach
    force = -normal * geom.n
    dissipated = c * approach**2 * dt
    # Hertz strain energy: integral of N_H d delta = (2/5) N_H delta.
    energy = (2.0 / 5.0) * elastic * delta
    tangential = jnp.zeros(3, force.dtype)
    if shear_on:
        v_t = _tangent(geom.v_rel, geom.n)
        tangential, history, slip, e_t = mindlin_deresiewicz(
            history, v_t * dt, geom.n, a, elastic, e_star, compliance, delta, friction
        )
        dissipated = dissipated + slip
        energy = energy + e_t
    return force + tangential, tangential, history, dissipated, energy


def pair_stiffness(config, params, i, j, mass, velocity):
    """(kn, ks) of every candidate pair: the Hertz tangent ``2 E* a`` and the
    Mindlin ``8 a / S`` at the largest overlap this scene can produce, bounded by
    all the kinetic energy of the fastest approach going into one contact, or by
    the static overlap under the weight of everything (a generous bound)."""
    radius = config.radius
    youngs, poisson = float(concrete(params["youngs"])), float(concrete(params["poisson"]))
    e_star, compliance = effective_moduli(youngs, poisson)
    r_star = radius[i] * radius[j] / (radius[i] + radius[j])
    m_star = mass[i] * mass[j] / (mass[i] + mass[j])
    vel = np.zeros((1, 3)) if velocity is None else np.asarray(concrete(velocity))
    v_max = float(np.max(np.linalg.norm(vel, axis=1), initial=0.0)) * 2.0 + 1e-12
    delta_kin = (15.0 * m_star * v_max**2 / (16.0 * e_star * np.sqrt(r_star))) ** 0.4
    g = float(concrete(params.get("gravity", 0.0))) if config.gravity else 0.0
    weight = mass.sum() * g
    delta_grav = (3.0 * weight / (4.0 * e_star * np.sqrt(r_star))) ** (2.0 / 3.0)
    delta = np.maximum(np.maximum(delta_kin, delta_grav), 1e-6 * r_star)
    a = np.sqrt(r_star * delta)
    kn = 2.0 * e_star * a
    ks = 8.0 * a / compliance if config.shear else 0.0 * kn
    return kn, ks


LAW = ContactLaw("hertz", PARAMS, init_history, pair, pair_stiffness)
