"""Single-pair kinematics and the pieces every contact law shares.

Kernels here take one pair and are lifted with ``vmap`` by the callers. Convention:
``n`` is the unit vector from particle i to particle j, ``overlap`` is
``R_i + R_j - |x_j - x_i|`` (positive in compression, negative in stretch, the seed's
epsilon in eq. 5.26), and ``v_rel`` is the velocity of j's contact point relative to
i's. Forces returned are those on particle i; j receives the opposite force.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class PairGeometry(NamedTuple):
    n: jnp.ndarray  # (3,) unit normal i -> j
    overlap: jnp.ndarray  # () m, positive = compression
    v_rel: jnp.ndarray  # (3,) m/s, contact point of j relative to i
    radius_i: jnp.ndarray
    radius_j: jnp.ndarray
    reduced_mass: jnp.ndarray  # () kg, m_i m_j / (m_i + m_j)


def safe_norm(x, axis=-1):
    """|x| with a finite gradient at x = 0 (the double-where trick)."""
    sq = jnp.sum(x * x, axis=axis, keepdims=True)
    nonzero = sq > 0
    safe_sq = jnp.where(nonzero, sq, 1.0)
    return jnp.squeeze(jnp.where(nonzero, jnp.sqrt(safe_sq), 0.0), axis)


def pair_geometry(
    separation, rest_length, v_i, v_j, w_i, w_j, radius_i, radius_j, mass_i, mass_j
):
    """Normal, overlap and contact-point relative velocity for one pair.

    ``separation`` is x_j - x_i (3,); ``rest_length`` is the centre distance with zero
    force (R_i + R_j). ``w_i``/``w_j`` are angular velocities or None (no rotations).
    """
    dist = safe_norm(separation)
    n = separation / jnp.where(dist > 0, dist, 1.0)
    v_rel = v_j - v_i
    if w_i is not None:
        v_rel = v_rel + jnp.cross(w_j, -radius_j * n) - jnp.cross(w_i, radius_i * n)
    reduced = mass_i * mass_j / (mass_i + mass_j)
    return PairGeometry(n, rest_length - dist, v_rel, radius_i, radius_j, reduced)


def dashpot_coefficient(damping_ratio, reduced_mass, stiffness):
    """C = 2 zeta sqrt(m* k) (seed eq. 5.28 with zeta from the restitution)."""
    return 2.0 * damping_ratio * jnp.sqrt(reduced_mass * stiffness)


def damping_ratio_from_restitution(e):
    """zeta = -ln(e) / sqrt(pi^2 + ln(e)^2): exact for a linear spring-dashpot."""
    log_e = jnp.log(e)
    return -log_e / jnp.sqrt(jnp.pi**2 + log_e**2)


def restitution_from_damping_ratio(zeta):
    """Inverse of ``damping_ratio_from_restitution`` (linear spring-dashpot)."""
    return jnp.exp(-jnp.pi * zeta / jnp.sqrt(1.0 - zeta**2))


def tangential_spring(shear_old, geom, dt, stiffness, normal_force, friction):
    """Incremental tangential spring with a Coulomb cap (seed eq. 5.27).

    The stored extension is turned into the current tangent plane, extended by the
    tangential relative velocity times dt, and capped at ``friction |N| / k_s``
    (``friction`` None: no cap). Returns (force on i (3,), new extension (3,),
    energy dissipated by slip in this step (J), stored elastic energy (J)).
    """
    n = geom.n
    v_t = geom.v_rel - jnp.dot(geom.v_rel, n) * n
    shear = shear_old - jnp.dot(shear_old, n) * n + v_t * dt
    force = stiffness * shear
    slip_work = jnp.zeros((), force.dtype)
    if friction is not None:
        limit = friction * jnp.abs(normal_force)
        magnitude = safe_norm(force)
        over = magnitude > limit
        scale = jnp.where(over, limit / jnp.where(over, magnitude, 1.0), 1.0)
        capped = force * scale
        slip = safe_norm(shear * (1.0 - scale))
        slip_work = jnp.where(over, limit * slip, 0.0)
        force = capped
        shear = shear * scale
    energy = 0.5 * stiffness * jnp.dot(shear, shear)
    return force, shear, slip_work, energy
