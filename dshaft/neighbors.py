"""The project's neighbour interface: the only module that imports jax_md.partition.

Unbonded contacts are found with a jax-md ``Dense`` neighbour list: ``allocate`` runs
on the host (outside jit) and sizes the buffer; ``update`` runs inside jit and sets an
overflow flag that the rollout driver checks on the host after each chunk, where it
re-allocates and re-runs the chunk. Contact history is kept per (i, slot) and is
carried across rebuilds by ``remap_history``, matching slots by partner index.

From ``CELL_LIST_MIN`` particles the candidates come from jax-md's cell list (cells
one cutoff wide, each particle looks in its 27 cells), so that building and
updating the list take O(N) time and memory; below it, the O(N^2) all-pairs
candidates are cheaper. The cell grid covers the particles' box at allocation
(plus one cutoff round it): positions are measured from its corner, and a particle
that leaves the box is hashed periodically back into it (jax-md takes the cell
index modulo the cells per side), which costs cell capacity but never a pair,
since every candidate is kept or dropped by its true (free-space) distance. A
cell that fills beyond its capacity sets the same overflow flag as the table.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

CELL_LIST_MIN = 2048  # particles from which the candidates come from a cell list


class Neighbours(NamedTuple):
    """A jax-md neighbour list and the corner its positions are measured from."""

    table: Any  # jax_md.partition.NeighborList over position - origin
    origin: jax.Array  # (3,) m


@functools.lru_cache(maxsize=64)
def _neighbour_fn(cutoff: float, skin: float, box: tuple | None):
    """jax-md's list functions; ``box`` (3,) m of the cell grid, None: all pairs."""
    from jax_md import partition, space

    displacement, _ = space.free()
    return partition.neighbor_list(
        displacement,
        box=1.0 if box is None else np.asarray(box),
        r_cutoff=cutoff,
        dr_threshold=skin,
        capacity_multiplier=1.25,
        disable_cell_list=box is None,
        format=partition.Dense,
    )


def _cell_box(position: np.ndarray, reach: float, cells: bool | None):
    """(corner (3,), box (3,) tuple or None) of the cell grid for ``position``."""
    n = position.shape[0]
    if cells is None:
        cells = n >= CELL_LIST_MIN
    if not cells or n == 0:
        return np.zeros(3), None
    low, high = position.min(axis=0), position.max(axis=0)
    # jax-md uses the cells only with more than three per side: pad thin boxes.
    box = np.maximum(high - low + 2.0 * reach, 3.5 * reach)
    return low - reach, tuple(float(b) for b in box)


def pairs_within(radius, position, factor: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j, of every pair of spheres closer than ``factor (r_i + r_j)``
    at ``position`` (N, 3) m: host arrays, from the same candidate search as the
    contact list (a cell list from ``CELL_LIST_MIN`` spheres, so O(N) memory and
    time), the distances then checked in float64."""
    radius = np.asarray(radius, np.float64)
    pos = np.asarray(position, np.float64)
    n = radius.shape[0]
    if n < 2:
        none = np.zeros(0, np.int64)
        return none, none
    # (a hair beyond the largest reach: the candidates may be found in float32)
    reach = 2.0 * float(factor) * float(radius.max()) * (1.0 + 1e-5)
    corner, box = _cell_box(pos, reach, None)
    table = _neighbour_fn(reach, 0.0, box).allocate(jnp.asarray(pos - corner))
    idx = np.asarray(table.idx)
    i = np.broadcast_to(np.arange(n)[:, None], idx.shape)
    keep = (idx < n) & (i < idx)
    i, j = i[keep], idx[keep]
    dist = np.linalg.norm(pos[j] - pos[i], axis=1)
    close = dist < factor * (radius[i] + radius[j])
    return i[close].astype(np.int64), j[close].astype(np.int64)


def contact_cutoff(radius: np.ndarray) -> tuple[float, float]:
    """(cutoff, skin) for spheres of these radii: touching pairs are always listed."""
    r_max = float(np.max(radius))
    return 2.0 * r_max, 0.5 * r_max


def allocate(
    radius: np.ndarray, position, extra_capacity: int = 0, capacity: int = 0, dtype=None,
    cells: bool | None = None,
) -> Neighbours:
    """A neighbour list for ``position`` (N, 3) m, sized on the host (outside jit).

    The automatic size is jax-md's ``int(1.25 max_occupancy + extra_capacity)``
    slots per particle. ``capacity`` > 0 asks for that many slots instead (raised to
    the current occupancy if smaller; at most N - 1). ``dtype`` is the float type
    the list will be updated with inside the step (the reference positions must
    match it), default that of ``position``. ``cells``: candidates from a cell
    list (True), from all pairs (False) or by size (None: from ``CELL_LIST_MIN``).
    """
    cutoff, skin = contact_cutoff(radius)
    host = np.asarray(position, np.float64)
    corner, box = _cell_box(host, cutoff + skin, cells)
    fn = _neighbour_fn(cutoff, skin, box)
    origin = jnp.asarray(corner, dtype if dtype is not None else host.dtype)
    pos = jnp.asarray(np.asarray(position), dtype) - origin
    n = pos.shape[0]
    nbrs = fn.allocate(pos, extra_capacity=int(extra_capacity) + int(capacity))
    if _width(nbrs) == 0 and n > 1:
        # At least one slot: a zero-width table has nothing to carry history with
        # when it grows (and the first contact would overflow it anyway).
        nbrs = fn.allocate(pos, extra_capacity=1)
    if capacity:
        occupancy = int(np.max(np.sum(np.asarray(nbrs.idx) < n, axis=1), initial=0))
        width = min(max(int(capacity), occupancy), _width(nbrs))
        nbrs = dataclasses.replace(nbrs, idx=nbrs.idx[:, :width], max_occupancy=width)
    return Neighbours(nbrs, origin)


def update(neighbours: Neighbours, position) -> Neighbours:
    """Rebuild the list if particles moved more than half the skin (inside jit).

    Positions enter without their gradient: the list only selects pairs, the
    forces of the selected pairs carry the derivatives.
    """
    shifted = jax.lax.stop_gradient(position) - neighbours.origin.astype(position.dtype)
    return neighbours._replace(table=neighbours.table.update(shifted))


def uses_cells(neighbours: Neighbours) -> bool:
    """Whether the candidates come from a cell list."""
    return neighbours.table.cell_list_fn is not None


def overflowed(neighbours) -> jax.Array:
    """Nonzero once any update since allocation needed more slots than it has
    (sticky: the flag stays set; the slots then miss pairs, so the chunk is void)."""
    return neighbours.table.did_buffer_overflow


def _width(table) -> int:
    return int(table.idx.shape[1])


def capacity(neighbours) -> int:
    """Slots per particle (K of the (N, K) partner table)."""
    return _width(neighbours.table)


def partner_index(neighbours) -> jax.Array:
    """(N, K) partner indices; padding slots hold N."""
    return neighbours.table.idx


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
