"""Visco-elastic bonds with a tension cut-off and permanent breakage (seed 5.26-5.27).

A bond acts in tension and compression, ``N = k_n eps + C v_approach``, while
``eps >= -eps_max``. Once stretched beyond ``eps_max`` it breaks for good; a broken
bond still pushes when its particles overlap (a closed crack carries compression)
but never pulls. Tangential springs (``k_s``) with an optional Coulomb cap act on
intact bonds and on closed cracks.

Thermal strain (``config.thermal_strain``, switched on by setting ``expansion`` or
``temperature_change``): a bond's rest length is ``L0 (1 + alpha_T dT)``, so ``eps``
above is the mechanical overlap ``L0 (1 + alpha_T dT) - |x_j - x_i|``: the spring,
its energy, the breakage test and a broken bond's contact all see it; a body heated
uniformly and free to expand carries no force (``thermal_strain``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft._util import concrete
from dshaft.params import Param
from dshaft.contacts.kinematics import (
    dashpot_coefficient,
    pair_geometry,
    tangential_spring,
)

PARAMS = (
    Param("kn", "N/m", 0.0, "normal bond stiffness k_n (seed eq. 5.26)", per_bond=True),
    Param("ks", "N/m", 0.0, "shear bond stiffness k_s", per_bond=True),
    Param("damping", "1", 0.0, "damping ratio zeta of the normal dashpot (seed eq. 5.28)",
          per_bond=True, enables="dashpots"),
    Param("friction", "1", 0.0, "Coulomb cap on the shear springs, f"),
    Param("eps_max", "m", float("inf"), "bond tension cut-off (seed eq. 5.26)"),
    # Thermal strain: the rest length L0 (1 + alpha_T dT) (PHYSICS.md 3).
    Param("expansion", "1/K", 0.0,
          "thermal expansion coefficient alpha_T of the bond's rest length",
          per_bond=True, enables="thermal_strain", minimum=0.0),
    Param("temperature_change", "K", 0.0,
          "temperature change dT from the stress-free state (a bond takes the mean "
          "of its two ends)", per_particle=True, enables="thermal_strain"),
)


def thermal_strain(config, params):
    """``alpha_T dT`` of every bond, the strain of its rest length: () when both
    parameters are scalars, else (B,); ``dT`` of a bond is the mean of its two
    ends' ``temperature_change`` (which is () or (N,))."""
    dT = jnp.asarray(params["temperature_change"])
    if dT.ndim:
        dT = 0.5 * (dT[config.bond_i] + dT[config.bond_j])
    return params["expansion"] * dT


def pair_stiffness(config, params):
    """(kn, ks) of every bond, (B,) N/m, for the critical time step."""
    n_b = config.n_bonds
    kn = np.broadcast_to(concrete(params["kn"]), (n_b,))
    ks = np.broadcast_to(concrete(params["ks"]), (n_b,)) if config.shear else 0.0 * kn
    return kn, ks


class BondOutput(NamedTuple):
    force_i: jnp.ndarray  # (B, 3) on particle i; j gets the opposite
    torque_i: jnp.ndarray | None  # (B, 3) on i
    torque_j: jnp.ndarray | None  # (B, 3) on j
    intact: jnp.ndarray  # (B,) bool after this step
    shear: jnp.ndarray | None  # (B, 3)
    damping_i: jnp.ndarray | None  # (B, 3) dashpot part of force_i (None: no dashpots)
    dissipated: jnp.ndarray  # () J dissipated by friction slip in this step
    energy: jnp.ndarray  # () J stored elastic energy


def bond_forces(config, params, disp, vel, omega, intact, shear, mass, dt):
    """Forces of all bonds, (B, ...) arrays; see ``BondOutput``.

    ``disp``/``vel``/``omega`` are (N, 3) (omega None without rotations), ``mass``
    (N,), ``intact`` (B,) and ``shear`` (B, 3) or None.
    """
    i, j = config.bond_i, config.bond_j
    dtype = disp.dtype
    ref = jnp.asarray(config.bond_vector, dtype)
    du = disp[j] - disp[i]
    rest = jnp.linalg.norm(ref, axis=1)
    radius = jnp.asarray(config.radius, dtype)
    n_b = i.shape[0]
    kn = jnp.broadcast_to(params["kn"], (n_b,))
    ks = jnp.broadcast_to(params["ks"], (n_b,))
    zeta = jnp.broadcast_to(params["damping"], (n_b,))
    w_i = omega[i] if omega is not None else None
    w_j = omega[j] if omega is not None else None
    friction = params["friction"] if config.friction else None
    eps_max = params["eps_max"] if config.breakage else None
    shear_in = shear if shear is not None else jnp.zeros((n_b, 3), dtype)
    heat = (jnp.broadcast_to(thermal_strain(config, params), (n_b,))
            if config.thermal_strain else None)

    def one(e0, d, r0, vi, vj, wi, wj, ri, rj, mi, mj, k, k_s, z, ok, s_old, th):
        g = pair_geometry(e0 + d, r0, vi, vj, wi, wj, ri, rj, mi, mj)
        # The stretch from the relative displacement alone: no cancellation of
        # |e0 + d| - |e0| in float32 (displacements are tiny next to d).
        dist = r0 - g.overlap
        overlap = -(2.0 * jnp.dot(e0, d) + jnp.dot(d, d)) / (dist + r0)
        if th is not None:
            # The mechanical overlap: from the rest length r0 (1 + alpha_T dT).
            overlap = overlap + th * r0
        g = g._replace(overlap=overlap)
        approach = -jnp.dot(g.v_rel, g.n)
        c = dashpot_coefficient(z, g.reduced_mass, k) if config.dashpots else 0.0
        normal = k * g.overlap + c * approach
        if eps_max is not None:
            ok = ok & (g.overlap >= -eps_max)
        touching = g.overlap > 0
        engaged = ok | touching
        normal = jnp.where(engaged, normal, 0.0)
        damp_i = jnp.where(engaged, -c * approach, 0.0) * g.n if config.dashpots else None
        energy = jnp.where(engaged, 0.5 * k * g.overlap**2, 0.0)
        f_i = -normal * g.n
        out = [f_i, None, None, ok, None, damp_i, jnp.zeros((), f_i.dtype), energy]
        if config.shear:
            f_t, s_new, slip, e_t = tangential_spring(
                s_old, g, dt, k_s, normal, friction
            )
            f_t = jnp.where(engaged, f_t, 0.0)
            s_new = jnp.where(engaged, s_new, 0.0)
            out[0] = f_i + f_t
            out[4] = s_new
            out[6] = jnp.where(engaged, slip, 0.0)
            out[7] = energy + jnp.where(engaged, e_t, 0.0)
            if wi is not None:
                out[1] = jnp.cross(ri * g.n, f_t)
                out[2] = jnp.cross(rj * g.n, f_t)
        return tuple(out)

    res = jax.vmap(one)(
        ref,
        du,
        rest,
        vel[i],
        vel[j],
        w_i,
        w_j,
        radius[i],
        radius[j],
        mass[i],
        mass[j],
        kn,
        ks,
        zeta,
        intact,
        shear_in,
        heat,
    )
    f_i, t_i, t_j, ok, s_new, damp_i, slip, energy = res
    return BondOutput(
        f_i, t_i, t_j, ok, s_new if shear is not None else None, damp_i, slip.sum(),
        energy.sum(),
    )
