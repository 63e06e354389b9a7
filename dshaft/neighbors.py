"""The project's neighbour interface: the only module that imports jax_md.partition.

Unbonded contacts are found with a jax-md ``Dense`` neighbour list: ``allocate`` runs
on the host (outside jit) and sizes the buffer; ``update`` runs inside jit and sets an
overflow flag that the rollout driver checks on the host after each chunk, where it
re-allocates and re-runs the chunk. Contact history is kept per (i, slot) and is
carried across rebuilds by ``remap_history``, matching slots by partner index.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np


@functools.lru_cache(maxsize=64)
def _neighbour_fn(cutoff: float, skin: float):
    from jax_md import partition, space

    displacement, _ = space.free()
    return partition.neighbor_list(
        displacement,
        box=1.0,
        r_cutoff=cutoff,
        dr_threshold=skin,
        capacity_multiplier=1.25,
        disable_cell_list=True,
        format=partition.Dense,
    )


def contact_cutoff(radius: np.ndarray) -> tuple[float, float]:
    """(cutoff, skin) for spheres of these radii: touching pairs are always listed."""
    r_max = float(np.max(radius))
    return 2.0 * r_max, 0.5 * r_max


def allocate(radius: np.ndarray, position, extra_capacity: int = 0):
    """A neighbour list for ``position`` (N, 3), sized on the host."""
    cutoff, skin = contact_cutoff(radius)
    fn = _neighbour_fn(cutoff, skin)
    return fn.allocate(jnp.asarray(position), extra_capacity=int(extra_capacity))


def update(neighbours, position):
    """Rebuild the list if particles moved more than half the skin (inside jit)."""
    return neighbours.update(position)


def overflowed(neighbours) -> jax.Array:
    return neighbours.did_buffer_overflow


def capacity(neighbours) -> int:
    return int(neighbours.idx.shape[1])


def partner_index(neighbours) -> jax.Array:
    """(N, K) partner indices; padding slots hold N."""
    return neighbours.idx


def remap_history(old_idx, new_idx, history):
    """Carry per-slot history from ``old_idx`` to ``new_idx`` slot order.

    Both are (N, K_old) and (N, K_new) partner tables; a slot whose partner was not
    listed before starts from zero history. Works for a grown capacity too.
    """
    match = new_idx[:, :, None] == old_idx[:, None, :]  # (N, K_new, K_old)
    n = old_idx.shape[0]
    match = match & (new_idx[:, :, None] < n)
    found = match.any(-1)
    src = jnp.argmax(match, axis=-1)

    def carry(h):
        gathered = jnp.take_along_axis(
            h, src.reshape(src.shape + (1,) * (h.ndim - 2)), axis=1
        )
        mask = found.reshape(found.shape + (1,) * (h.ndim - 2))
        return jnp.where(mask, gathered, 0)

    return jax.tree_util.tree_map(carry, history)
