"""Average stress over a representative volume, Love-Weber (seed eq. 5.17).

``sigma = -(1/V) sum_c l^c (x) f^c`` over the bonds whose both ends lie in the
region, ``l^c`` the branch vector from particle i to j and ``f^c`` the force that i
exerts on j. Tension is positive. For the FCC lattice with central springs under a
uniform strain this reproduces ``C11 = 2 k_n / a``, ``C12 = C44 = k_n / a``
(PHYSICS.md section 2), which the tests check.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dshaft.mechanics import loads as ld
from dshaft.contacts.bonds import bond_forces
from dshaft.errors import InputError


def average_stress(scene, state=None, region=None, volume=None):
    """(3, 3) average stress tensor, Pa, of a bonded mechanics scene.

    ``state``: the state to evaluate (default the scene's; e.g. ``relaxed.state``
    or ``result.final.state``). ``region``: (N,) bool mask of the nodes in the
    volume (default all). ``volume``: m^3 (default the nodes' own volume,
    count x d^3/sqrt 2).
    """
    config = scene.config
    if not config.n_bonds:
        raise InputError("average_stress needs a bonded scene (no bonds here)")
    state = scene.state if state is None else state
    params = scene.params
    n = config.n_particles
    region = np.ones(n, bool) if region is None else np.asarray(region, bool)
    if region.shape != (n,):
        raise InputError(f"region must be a boolean mask of shape ({n},)")
    if volume is None:
        d = config.lattice_spacing or 2.0 * float(np.max(config.radius))
        volume = region.sum() * d**3 / np.sqrt(2.0)
    disp = jnp.asarray(state.displacement)
    vel = jnp.zeros_like(disp)
    omega = None if state.angular_velocity is None else jnp.zeros_like(disp)
    out = bond_forces(
        config, params, disp, vel, omega, jnp.asarray(state.bond_intact),
        None if state.bond_shear is None else jnp.asarray(state.bond_shear),
        ld.masses(config, params), 0.0,
    )
    branch = jnp.asarray(config.bond_vector, disp.dtype) + disp[config.bond_j] - disp[config.bond_i]
    inside = jnp.asarray(region[config.bond_i] & region[config.bond_j])
    force_on_j = -out.force_i
    contrib = branch[:, :, None] * force_on_j[:, None, :]
    total = jnp.sum(jnp.where(inside[:, None, None], contrib, 0.0), axis=0)
    return -total / volume
