"""Hertz normal contact with a Tsuji-type dashpot (seed 5.21-5.23).

N = (4/3) E* sqrt(R*) delta^(3/2) + C v_approach, with C = 2 zeta sqrt(m* k_t) and
k_t = dN/d delta = 2 E* a, a = sqrt(R* delta) (Tsuji et al. 1992 form: restitution
then barely depends on impact speed, which ``calibration.fit_restitution`` measures).
Tangential: placeholder no-slip Mindlin spring 8 a / S (being replaced by the full
Mindlin-Deresiewicz history law).
"""

from __future__ import annotations

import jax.numpy as jnp

from dshaft.contacts.kinematics import tangential_spring


def _safe_sqrt(x):
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def effective_moduli(youngs, poisson):
    """(E*, S) for two spheres of one material: 1/E* = 2(1-nu^2)/E, S = 2(2-nu)/G."""
    shear_modulus = youngs / (2.0 * (1.0 + poisson))
    e_star = youngs / (2.0 * (1.0 - poisson**2))
    compliance = 2.0 * (2.0 - poisson) / shear_modulus
    return e_star, compliance


def init_history(shape, dtype):
    return {"shear": jnp.zeros(shape + (3,), dtype)}


def pair(params, geom, history, dt, friction, shear_on):
    e_star, compliance = effective_moduli(params["youngs"], params["poisson"])
    r_star = geom.radius_i * geom.radius_j / (geom.radius_i + geom.radius_j)
    delta = jnp.maximum(geom.overlap, 0.0)
    a = _safe_sqrt(r_star * delta)
    elastic = (4.0 / 3.0) * e_star * a * delta
    k_tangent = 2.0 * e_star * a
    approach = -jnp.dot(geom.v_rel, geom.n)
    c = 2.0 * params["damping"] * _safe_sqrt(geom.reduced_mass * k_tangent)
    normal = elastic + c * approach
    force = -normal * geom.n
    dissipated = c * approach**2 * dt
    energy = (2.0 / 5.0) * elastic * delta
    tangential = jnp.zeros(3, force.dtype)
    if shear_on:
        k_s = 8.0 * a / compliance
        tangential, shear, slip, e_t = tangential_spring(
            history["shear"], geom, dt, k_s, normal, friction
        )
        history = {"shear": shear}
        dissipated = dissipated + slip
        energy = energy + e_t
    return force + tangential, tangential, history, dissipated, energy
