"""Unbonded contacts over a dense neighbour table: every pair seen from both sides.

Each particle sums the forces of its own slots, so no scatter is needed; energies and
dissipation are halved because each pair appears twice. Bonded pairs are excluded
(the bond law covers them, broken or not).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import neighbors
from dshaft.contacts import LAWS
from dshaft.contacts.kinematics import pair_geometry


class ContactState(NamedTuple):
    neighbours: Any  # the neighbour list (dshaft.neighbors)
    history: dict  # per-slot arrays (N, K, ...)


def bond_partner_table(config) -> np.ndarray:
    """(N, max_degree) bonded partners of each node, padded with -1."""
    n = config.n_particles
    pairs = np.concatenate(
        [
            np.stack([config.bond_i, config.bond_j], 1),
            np.stack([config.bond_j, config.bond_i], 1),
        ]
    )
    degree = np.bincount(pairs[:, 0], minlength=n)
    width = max(int(degree.max(initial=0)), 1)
    table = np.full((n, width), -1, np.int64)
    order = np.argsort(pairs[:, 0], kind="stable")
    pairs = pairs[order]
    start = np.concatenate([[0], np.cumsum(degree)[:-1]])
    slot = np.arange(len(pairs)) - start[pairs[:, 0]]
    table[pairs[:, 0], slot] = pairs[:, 1]
    return table


def init_contacts(config, position, dtype, extra_capacity=0) -> ContactState:
    """Allocate the neighbour list at ``position`` (N, 3) m (host) and zero history.

    ``config.neighbour_capacity`` > 0 fixes the slots per particle; otherwise
    jax-md's automatic size plus ``extra_capacity``.
    """
    nbrs = neighbors.allocate(
        config.radius, position, extra_capacity, config.neighbour_capacity, dtype
    )
    law = LAWS[config.contact]
    k = neighbors.capacity(nbrs)
    return ContactState(nbrs, law.init_history((config.n_particles, k), dtype))


def grow(config, cstate: ContactState, position, extra_capacity) -> ContactState:
    """Re-allocate a larger list on the host at ``position``, carrying the history.

    Used by ``dshaft.run`` after an overflow: the chunk is then re-run from the
    state whose contacts are ``cstate`` (which had not overflowed).
    """
    dtype = jax.tree_util.tree_leaves(cstate.history)[0].dtype
    capacity = max(config.neighbour_capacity, neighbors.capacity(cstate.neighbours))
    fresh = neighbors.allocate(config.radius, position, extra_capacity, 0, dtype)
    if neighbors.capacity(fresh) <= capacity:
        fresh = neighbors.allocate(
            config.radius, position, 0, capacity + max(int(extra_capacity), 1), dtype
        )
    history = neighbors.remap_history(
        neighbors.partner_index(cstate.neighbours),
        neighbors.partner_index(fresh),
        cstate.history,
    )
    return ContactState(fresh, history)


def contact_forces(config, params, pos, vel, omega, cstate, mass, dt):
    """(force (N,3), torque (N,3) or None, new ContactState, dissipated J, energy J)."""
    law = LAWS[config.contact]
    old_idx = neighbors.partner_index(cstate.neighbours)
    nbrs = neighbors.update(cstate.neighbours, pos)
    idx = neighbors.partner_index(nbrs)
    history = neighbors.remap_history(old_idx, idx, cstate.history)
    n = config.n_particles
    valid = idx < n
    if config.n_bonds:
        table = jnp.asarray(bond_partner_table(config))
        valid = valid & ~jnp.any(idx[:, :, None] == table[:, None, :], -1)
    j = jnp.where(valid, idx, 0)
    radius = jnp.asarray(config.radius, pos.dtype)
    friction = params["friction"] if config.friction else None
    shear_on = config.shear

    def one(xi, xj, vi, vj, wi, wj, ri, rj, mi, mj, hist, ok):
        g = pair_geometry(xj - xi, ri + rj, vi, vj, wi, wj, ri, rj, mi, mj)
        f, f_t, new_hist, diss, energy = law.pair(
            params, g, hist, dt, friction, shear_on
        )
        active = ok & (g.overlap > 0)
        torque = jnp.cross(ri * g.n, f_t) if wi is not None else None
        zero = jax.tree_util.tree_map(jnp.zeros_like, new_hist)
        new_hist = jax.tree_util.tree_map(
            lambda a, b: jnp.where(active, a, b), new_hist, zero
        )
        mask = lambda x: jnp.where(active, x, 0.0)
        return (
            mask(f),
            None if torque is None else mask(torque),
            new_hist,
            mask(diss),
            mask(energy),
        )

    per_slot = jax.vmap(
        jax.vmap(one, in_axes=(None, 0, None, 0, None, 0, None, 0, None, 0, 0, 0))
    )
    w = omega
    f, t, history, diss, energy = per_slot(
        pos,
        pos[j],
        vel,
        vel[j],
        w,
        None if w is None else w[j],
        radius,
        radius[j],
        mass,
        mass[j],
        history,
        valid,
    )
    torque = None if t is None else t.sum(1)
    return (
        f.sum(1),
        torque,
        ContactState(nbrs, history),
        0.5 * diss.sum(),
        0.5 * energy.sum(),
    )
