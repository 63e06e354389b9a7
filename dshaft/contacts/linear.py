"""Unbonded linear spring-dashpot contact (seed eqs. 5.26-5.28 without the bond).

While the spheres overlap, ``N = k_n eps + C v_approach`` with ``C = 2 zeta sqrt(m*
k_n)``. The force is not clipped at zero during rebound, so the contact lasts exactly
``t_c = pi / sqrt(k_n/m* - (C/2m*)^2)`` and the restitution is exactly
``exp(-pi zeta / sqrt(1 - zeta^2))`` (5.28), which the validation checks.
"""

from __future__ import annotations

import jax.numpy as jnp

import numpy as np

from dshaft._util import concrete
from dshaft.contacts.kinematics import dashpot_coefficient, tangential_spring
from dshaft.contacts.law import ContactLaw
from dshaft.params import Param

PARAMS = (
    Param("kn", "N/m", 0.0, "normal stiffness k_n (seed eq. 5.26)", per_bond=True),
    Param("ks", "N/m", 0.0, "shear stiffness k_s", per_bond=True),
    Param("damping", "1", 0.0, "damping ratio zeta of the normal dashpot (seed eq. 5.28)",
          per_bond=True, enables="dashpots"),
    Param("friction", "1", 0.0, "Coulomb friction coefficient f"),
)


def init_history(shape, dtype):
    """Per-slot history: the tangential spring extension."""
    return {"shear": jnp.zeros(shape + (3,), dtype)}


def pair(params, geom, history, dt, friction, shear_on):
    """Force on i, new history, dissipated work (J) and stored energy (J), one pair."""
    kn = params["kn"]
    approach = -jnp.dot(geom.v_rel, geom.n)
    c = dashpot_coefficient(params["damping"], geom.reduced_mass, kn)
    normal = kn * geom.overlap + c * approach
    force = -normal * geom.n
    dissipated = c * approach**2 * dt
    energy = 0.5 * kn * geom.overlap**2
    tangential = jnp.zeros(3, force.dtype)
    if shear_on:
        tangential, shear, slip, e_t = tangential_spring(
            history["shear"], geom, dt, params["ks"], normal, friction
        )
        history = {"shear": shear}
        dissipated = dissipated + slip
        energy = energy + e_t
    return force + tangential, tangential, history, dissipated, energy


def pair_stiffness(config, params, i, j, mass, velocity):
    """(kn, ks) of every candidate pair: the constant spring stiffnesses."""
    kn = np.full(len(i), float(concrete(params["kn"])))
    ks = np.full(len(i), float(concrete(params["ks"]))) if config.shear else 0.0 * kn
    return kn, ks


LAW = ContactLaw("linear", PARAMS, init_history, pair, pair_stiffness)
