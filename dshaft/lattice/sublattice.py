"""The FCC "100" lattice as four simple-cubic sub-lattices, and moving data onto them.

Every node is a conventional cubic cell ``c`` (edge ``a = d sqrt 2``) plus one of four
basis offsets ``b`` (``dshaft.lattice.fcc`` keeps nodes as integer half-cell
coordinates ``q = 2c + b``). Each basis is one dense ``(nx, ny, nz)`` array over the
cells, with no empty sites in a full block, and a nearest-neighbour bond joins basis
``i`` at cell ``c`` to basis ``j`` at cell ``c + delta``, ``delta`` in {-1, 0, 1}^3:
24 bond families, four for each pair of bases, every bond in exactly one.

``layout(config)`` finds this structure in a config's node and bond tables (host
side, once per config) or returns None; ``to_sub``/``from_sub`` move (N, 3) particle
arrays to [basis][component] arrays and back; ``pad``/``read`` give the shifted
views a stencil reads its neighbours through. The mechanics stencil
(``dshaft.mechanics.backends.stencil``) and its packed time loop use them.
"""

from __future__ import annotations

import functools
import itertools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from dshaft.lattice.fcc import NEIGHBOUR_VECTORS, SQRT2


class Family(NamedTuple):
    """One of the 24 bond families: basis i at cell c to basis j at cell c + delta."""

    i: int
    j: int
    delta: tuple  # cell offset of the j end
    ref: tuple  # rest separation x_j - x_i, m (three floats)


class Layout(NamedTuple):
    """Where each particle sits on the four sub-lattices (all numpy, static)."""

    cells: tuple  # (nx, ny, nz) conventional cells
    periodic: tuple  # three bools
    families: tuple  # 24 Family
    occupancy: np.ndarray  # (4, nx, ny, nz) 1.0 where a node sits
    site_of_particle: np.ndarray  # (N,) int32 flat index into (4, nx, ny, nz)
    particle_of_site: np.ndarray  # (4 nx ny nz,) int32, N for an empty site
    spacing: float  # rest length d, m
    # A full block in lexicographic site order: the (N, ...) particle array reshapes
    # to (nx, 2, ny, 2, nz, ...) = (cell x, basis x, cell y, basis y, cell z), and
    # the basis z offset follows from the parity. No gather, no mask.
    compact: bool = False


# The (x, y) half-cell offsets of the four bases; z follows from the parity. The
# order is arbitrary but fixed (it decides which end of a family is "i", which
# XLA's fusion is sensitive to: this one measured fastest).
_BASIS_XY = ((0, 0), (1, 1), (1, 0), (0, 1))


def _basis(parity: int):
    """The four half-cell offsets of one cubic cell whose coordinate sum has the
    lattice's parity."""
    return tuple((bx, by, (parity - bx - by) % 2) for bx, by in _BASIS_XY)


def _families(basis, unit: float) -> tuple:
    vectors = {tuple(int(a) for a in v) for v in NEIGHBOUR_VECTORS}
    out = []
    for i, j in itertools.combinations(range(4), 2):
        for delta in itertools.product((-1, 0, 1), repeat=3):
            v = tuple(2 * delta[k] + basis[j][k] - basis[i][k] for k in range(3))
            if v in vectors:
                out.append(Family(i, j, delta, tuple(float(x * unit) for x in v)))
    assert len(out) == 24  # 6 pairs x 4: every node has 12 neighbours
    return tuple(out)


@functools.lru_cache(maxsize=32)
def layout(config) -> Layout | None:
    """The sub-lattice layout of a config, or None when its bonds are not a full
    nearest-neighbour FCC table (host-side check, once per config)."""
    vec = np.asarray(config.bond_vector, float)
    length = np.linalg.norm(vec, axis=1)
    d = float(length[0])
    if not np.allclose(length, d, rtol=1e-9, atol=0.0):
        return None
    unit = d / SQRT2
    ref = np.asarray(config.reference, float)
    q_float = ref / unit
    q = np.rint(q_float).astype(np.int64)
    v_int = np.rint(vec / unit).astype(np.int64)
    if np.abs(q_float - q).max() > 1e-6 or np.abs(vec / unit - v_int).max() > 1e-6:
        return None
    if np.any(q.sum(1) % 2) and np.any(q.sum(1) % 2 == 0):
        return None
    q -= q.min(0)
    shape = tuple(int(s) for s in q.max(0) + 1)  # extent in half-cell sites
    # Which axes wrap: bonds whose end is not at i + v, and by how much.
    i, j = np.asarray(config.bond_i), np.asarray(config.bond_j)
    gap = q[i] + v_int - q[j]
    periodic = []
    for k in range(3):
        wrap = np.abs(gap[:, k])
        wrap = wrap[wrap > 0]
        if wrap.size and not np.all(wrap == shape[k]):
            return None
        periodic.append(bool(wrap.size))
        if wrap.size and (shape[k] < 4 or shape[k] % 2):
            return None
    shape_arr = np.array(shape)
    flat = np.ravel_multi_index(q.T, shape)
    if np.unique(flat).size != flat.size:
        return None
    occupied = np.zeros(shape, bool)
    occupied.flat[flat] = True
    # The full nearest-neighbour table of the occupied sites must equal the bonds
    # (as sorted arrays of pair keys: sets of tuples are too slow at 4M nodes).
    n_sites = int(np.prod(shape))

    def keys(a, b):
        return np.minimum(a, b).astype(np.int64) * n_sites + np.maximum(a, b)

    expected = []
    for v in NEIGHBOUR_VECTORS[:6]:
        other = q + v
        ok = np.ones(len(q), bool)
        for k in range(3):
            if periodic[k]:
                other[:, k] %= shape_arr[k]
            else:
                ok &= (other[:, k] >= 0) & (other[:, k] < shape_arr[k])
        site = np.ravel_multi_index(np.where(ok[:, None], other, 0).T, shape)
        ok &= occupied.flat[site]
        expected.append(keys(flat[ok], site[ok]))
    expected = np.unique(np.concatenate(expected))
    actual = np.sort(keys(flat[i], flat[j]))
    if actual.size != expected.size or not np.array_equal(actual, expected):
        return None
    # Cells and basis: q = 2 c + b.
    parity = int(q[0].sum() % 2)
    basis = _basis(parity)
    cells = tuple(int(c) for c in q.max(0) // 2 + 1)
    b_of_xy = np.zeros((2, 2), np.int64)
    for b, (bx, by) in enumerate(_BASIS_XY):
        b_of_xy[bx, by] = b
    b_index = b_of_xy[q[:, 0] % 2, q[:, 1] % 2]
    cell = q // 2
    site = (b_index * int(np.prod(cells))
            + np.ravel_multi_index(cell.T, cells)).astype(np.int64)
    n_total = 4 * int(np.prod(cells))
    occupancy = np.zeros(n_total)
    occupancy[site] = 1.0
    # int32 indices work the same with and without jax_enable_x64.
    particle_of_site = np.full(n_total, len(q), np.int32)
    particle_of_site[site] = np.arange(len(q))
    lexicographic = np.all(np.diff(flat) > 0)
    compact = bool(n_total == len(q) and lexicographic)
    return Layout(cells, tuple(periodic), _families(basis, unit),
                  occupancy.reshape((4,) + cells), site.astype(np.int32),
                  particle_of_site, d, compact)


# --- moving between particle arrays and sub-lattice arrays --------------------------


def scalar_to_sub(lay: Layout, values):
    """(N, ...) particle values -> [basis] (nx, ny, nz, ...) arrays (zeros on empty
    sites)."""
    nx, ny, nz = lay.cells
    rest = values.shape[1:]
    if lay.compact:
        r = values.reshape((nx, 2, ny, 2, nz) + rest)
        return [r[:, bx, :, by] for bx, by in _BASIS_XY]
    pad = jnp.zeros((1,) + rest, values.dtype)
    grid = jnp.concatenate([values, pad])[lay.particle_of_site]
    grid = grid.reshape((4,) + lay.cells + rest)
    return [grid[b] for b in range(4)]


def to_sub(lay: Layout, values):
    """(N, 3) particle values -> [basis][component] (nx, ny, nz) arrays (zeros on
    empty sites)."""
    return [[x[..., c] for c in range(3)] for x in scalar_to_sub(lay, values)]


def from_sub(lay: Layout, arrays):
    """[basis][component] (nx, ny, nz) arrays -> (N, 3) particle values."""
    per_basis = [jnp.stack(arrays[b], axis=-1) for b in range(4)]  # (nx, ny, nz, 3)
    if lay.compact:
        at = {xy: per_basis[b] for b, xy in enumerate(_BASIS_XY)}
        rows = [jnp.stack([at[bx, 0], at[bx, 1]], axis=2)
                for bx in (0, 1)]  # (nx, ny, 2, nz, 3)
        return jnp.stack(rows, axis=1).reshape(-1, 3)  # (nx, 2, ny, 2, nz, 3)
    flat = jnp.stack(per_basis).reshape(-1, 3)
    return flat[lay.site_of_particle]



# --- shifted views -------------------------------------------------------------------


def pad(x, periodic):
    """``x`` (nx, ny, nz) padded by one cell on every side: zeros beyond a free
    edge, the opposite face on a periodic axis. Padding once per array (and reading
    shifted windows of it) lets XLA fuse the reads into one pass per output."""
    for k in range(3):
        if periodic[k]:
            width = [(0, 0)] * 3
            width[k] = (1, 1)
            x = jnp.pad(x, width, mode="wrap")
    width = [(0, 0) if periodic[k] else (1, 1) for k in range(3)]
    return jnp.pad(x, width) if any(w != (0, 0) for w in width) else x


def read(padded, delta):
    """The window of a ``pad``-ed array holding the values at cell ``c + delta``."""
    return padded[tuple(slice(1 + dk, padded.shape[k] - 1 + dk)
                        for k, dk in enumerate(delta))]


def tuples(rows):
    return tuple(tuple(x) for x in rows)
