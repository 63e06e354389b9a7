"""The thermal grid's nodes on the four simple-cubic sub-lattices: the layout a
compiled chunk computes in (``dshaft.thermal.step``).

The dense grid (``geometry``) holds a site (i, j, k) for every half-cell point, and
only those with i + j + k even can be nodes: half of every dense array is holes.
The even sites are ``q = 2 c + b``, with ``c`` a cubic cell of ``cells(shape) =
ceil(n / 2)`` per axis and ``b`` one of the four ``BASES`` (the bases of
``dshaft.lattice.sublattice`` for parity 0, in its order). A packed array is
``(..., 4, cx, cy, cz)``: one dense simple-cubic array per basis, half the dense
size. Along a half vector ``h`` a site of basis ``b`` at cell ``c`` has its
neighbour on basis ``FORWARD[b][h][0]`` at cell ``c + FORWARD[b][h][1]`` (``BACKWARD``
for ``-h``), so every neighbour is again a static shifted window, now of one
of four arrays padded by one cell (``pad``, ``dshaft.lattice.sublattice.read``).

Where an axis has an odd number of sites, the last cell layer holds sites beyond
the grid ("extension sites"); ``pack`` fills them with a value the caller chooses
(zero weight, a finite conductivity) and ``unpack`` drops them. A periodic axis
needs an even number of sites (the FCC parity wraps only then). A box of the grid
((lo, hi) per axis, in sites) is held on the cells ``cell_box(box)``, which cover
it; ``box_mask`` tells which of their sites lie in the box itself.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import InputError
from dshaft.lattice import HALF_VECTORS

# (bx, by, bz) half-cell offsets: sublattice._BASIS_XY with z from the even parity.
BASES = ((0, 0, 0), (1, 1, 0), (1, 0, 1), (0, 1, 1))


def _neighbour(b: int, v) -> tuple:
    """(basis, cell offset) of the site one half vector ``v`` from basis ``b``."""
    q = tuple(o + int(x) for o, x in zip(BASES[b], v))
    other = BASES.index(tuple(x % 2 for x in q))
    return other, tuple((x - o) // 2 for x, o in zip(q, BASES[other]))


FORWARD = tuple(tuple(_neighbour(b, v) for v in HALF_VECTORS) for b in range(4))
BACKWARD = tuple(tuple(_neighbour(b, -v) for v in HALF_VECTORS) for b in range(4))


def cells(shape) -> tuple:
    """Cells per axis of a dense grid of ``shape`` sites: ceil(n / 2)."""
    return tuple((int(n) + 1) // 2 for n in shape)


def check_grid(shape, periodic) -> None:
    """A periodic axis must have an even number of sites (``InputError``)."""
    for a, (n, wraps) in enumerate(zip(shape, periodic)):
        if wraps and n % 2:
            raise InputError(f"grid axis {a} is periodic with n={n} sites; the FCC "
                             "lattice wraps only over an even number of sites")


def cell_box(box) -> tuple:
    """The cells ((lo, hi) per axis) that cover the site box ``box``."""
    return tuple((lo // 2, (hi + 1) // 2) if hi > lo else (0, 0) for lo, hi in box)


def box_size(box) -> tuple:
    return tuple(hi - lo for lo, hi in box)


def _site_region(shape, cbox) -> tuple:
    """The dense sites ((lo, hi) per axis) that the cells ``cbox`` hold, clipped."""
    return tuple((2 * lo, min(2 * hi, n)) for (lo, hi), n in zip(cbox, shape))


def pack(x, fill=0.0, cbox=None):
    """(..., nx, ny, nz) dense -> (..., 4, *cells) packed, over the cells ``cbox``
    (None: all); extension sites get ``fill``."""
    shape = x.shape[-3:]
    cbox = tuple((0, c) for c in cells(shape)) if cbox is None else cbox
    region = _site_region(shape, cbox)
    lead = (slice(None),) * (x.ndim - 3)
    x = x[lead + tuple(slice(lo, hi) for lo, hi in region)]
    n_cells = box_size(cbox)
    widths = [(0, 0)] * (x.ndim - 3) + [(0, 2 * c - (hi - lo))
                                         for c, (lo, hi) in zip(n_cells, region)]
    if any(w != (0, 0) for w in widths):
        x = jnp.pad(x, widths, constant_values=fill)
    r = x.reshape(x.shape[:-3] + sum(((c, 2) for c in n_cells), ()))
    return jnp.stack([r[lead + (slice(None), bx, slice(None), by, slice(None), bz)]
                      for bx, by, bz in BASES], axis=-4)


def unpack(p, shape, cbox=None):
    """(..., 4, *cells of cbox) packed -> the dense sites those cells hold
    (``shape``: the whole grid's; all of it when ``cbox`` is None), 0 at odd sites."""
    n_cells = p.shape[-3:]
    cbox = tuple((0, c) for c in n_cells) if cbox is None else cbox
    region = _site_region(shape, cbox)
    lead = p.shape[:-4]
    zero = jnp.zeros(lead + n_cells, p.dtype)
    parts = [p[..., BASES.index(o), :, :, :] if o in BASES else zero
             for o in np.ndindex(2, 2, 2)]
    s = jnp.stack(parts, -4).reshape(lead + (2, 2, 2) + n_cells)
    k = len(lead)
    order = list(range(k)) + [k + 3, k, k + 4, k + 1, k + 5, k + 2]
    s = s.transpose(order).reshape(lead + tuple(2 * c for c in n_cells))
    return s[(Ellipsis,) + tuple(slice(0, hi - lo) for lo, hi in region)]


def unpack_into(dense, p, cbox):
    """``dense`` (nx, ny, nz) with its even sites held by the cells ``cbox`` taken
    from the packed ``p`` (its odd sites keep their values)."""
    start = tuple(2 * lo for lo, _ in cbox)
    region = unpack(p, dense.shape, cbox).astype(dense.dtype)
    parity = sum(jax.lax.broadcasted_iota(jnp.int32, region.shape, a)
                 for a in range(3)) % 2
    old = jax.lax.dynamic_slice(dense, start, region.shape)
    return jax.lax.dynamic_update_slice(dense, jnp.where(parity == 0, region, old),
                                        start)


def pad(p, periodic, fill=0.0):
    """Packed ``p`` (..., 4, cx, cy, cz) padded by one cell on each of its last three
    axes: the opposite face on a periodic axis, ``fill`` beyond a free edge."""
    lead = [(0, 0)] * (p.ndim - 3)
    for a in range(3):
        if periodic[a]:
            width = [(0, 0)] * 3
            width[a] = (1, 1)
            p = jnp.pad(p, lead + width, mode="wrap")
    width = [(0, 0) if periodic[a] else (1, 1) for a in range(3)]
    if any(w != (0, 0) for w in width):
        p = jnp.pad(p, lead + width, constant_values=fill)
    return p


def box_mask(shape, box) -> np.ndarray:
    """(4, *cells of cell_box(box)) bool: the packed site lies in the site box
    ``box`` (and so inside the grid)."""
    cbox = cell_box(box)
    out = np.zeros((4,) + box_size(cbox), bool)
    for b, off in enumerate(BASES):
        idx = np.indices(box_size(cbox))
        inside = np.ones(box_size(cbox), bool)
        for a in range(3):
            q = 2 * (idx[a] + cbox[a][0]) + off[a]
            inside &= (q >= box[a][0]) & (q < box[a][1]) & (q < shape[a])
        out[b] = inside
    return out


def flat_index(shape, flat) -> np.ndarray:
    """Flat packed indices (into (4, *cells)) of the even dense sites ``flat`` (flat
    C-order indices into ``shape``)."""
    q = np.stack(np.unravel_index(np.asarray(flat, np.int64), shape), -1)
    if np.any(q.sum(-1) % 2):
        raise ValueError("flat_index: odd sites are not on the sub-lattices")
    basis = np.array([BASES.index(tuple(o)) for o in (q % 2)], np.int64).reshape(-1)
    cell = np.ravel_multi_index(tuple((q // 2).T), cells(shape))
    return basis * math.prod(cells(shape)) + cell
