"""The regular-lattice fast path: bond forces from array slices on four sub-lattices.

An FCC lattice of orientation "100" is four interpenetrating simple-cubic lattices:
every node is a conventional cubic cell ``c`` (edge ``a = d sqrt 2``) plus one of
four basis offsets ``b`` (``dshaft.lattice`` keeps nodes as integer half-cell
coordinates ``q = 2c + b``). Each displacement component of each basis is one dense
``(nx, ny, nz)`` array over the cells, with no empty sites in a full block, and a
nearest-neighbour bond joins basis ``i`` at cell ``c`` to basis ``j`` at cell
``c + delta`` with ``delta`` in {-1, 0, 1}^3: 24 bond families, four for each pair
of bases, and every bond of the lattice in exactly one family. So instead of
gathering both ends of every bond and scattering the forces back (the generic path
in ``dshaft.contacts.bonds``), each family is evaluated once on whole arrays, its
neighbour read as a shifted view (padded with zeros beyond a free edge, wrapped on
a periodic axis), and the reaction (Newton's third law) is added to the other
basis by the opposite shift: no gather, no scatter, and the square root and the
division of each bond are done once, not from both ends.

The law is the one of ``bonds.bond_forces`` without shear and breakage:
``N = k_n (d - |x_j - x_i|) + C v_approach``, ``C = 2 zeta sqrt(m* k_n)`` (seed
eqs. 5.26 and 5.28), force on i ``-N n_ij``; with thermal strain
(``config.thermal_strain``) the rest length is ``d (1 + alpha_T dT)``. The stretch is formed from the relative
displacement (``2 e.du + du.du``), never as the difference of two lengths, so it
keeps its precision in float32. Which scenes it serves (a bonded "100" lattice whose
bond table is every nearest-neighbour pair of its nodes, no shear springs, rotations
or breakage) is decided once, by ``dshaft.mechanics.simulator.make_simulator``;
this module does not re-check it.

Cost (issue 5): a full block whose particles are in lexicographic site order (every
``fcc_block``) maps to the sub-lattices by a reshape (``Layout.compact``): no gather
per step and no scatter in its transpose; other lattices (a shaft in its soil) use
index tables and a mask of occupied sites. Between observations the time loop runs
on the sub-lattice arrays themselves (``backends.packed``), so neither conversion is
paid per step. The step leaves the stored energy to the observer
(``elastic_energy``, called by ``dshaft.mechanics.energy``). Without dashpots the
bond forces carry a hand-written reverse pass (``_spring_forces``): the same
24-family stencil applied to the cotangent (the bond stiffness matrices are
symmetric), instead of the autodiff transpose of every slice, pad and product.

Per-bond fields (a soil layer's or a defect's stiffness and damping): ``kn`` and
``damping`` may be scalars or (B,) arrays in the config's bond order. An array
becomes one array per family over its box (``per_family``): a gather through an
index table built on the host once per config (``_bond_tables``), on loop-invariant
parameters: XLA hoists it out of the loop over steps (a rollout gathers once per
checkpointed chunk), and a 32k block with per-bond ``kn`` and ``damping`` steps as
fast as with scalars. A scalar takes no gather at all (the kernels branch on it
statically) and traces the same step as before. The springs-only reverse pass
returns a per-bond ``kn``'s cotangent per family, which the gather's transpose
scatters back to bond order. The thermal strain ``alpha_T dT`` of the rest length
(``bonds.thermal_strain``: a per-node ``temperature_change`` is averaged over each
bond's ends in bond order) is such a field too: a scalar when ``expansion`` and
``temperature_change`` are, else one array per family; it enters the spring's
``1 - d'/r`` in ``_spring_scale`` and the reverse pass returns its cotangent.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.contacts.bonds import thermal_strain
from dshaft.lattice import sublattice as sub
from dshaft.lattice.sublattice import Family, Layout, from_sub, layout, scalar_to_sub, to_sub


class StencilOutput(NamedTuple):
    force: jax.Array  # (N, 3) N, total bond force on each particle
    damping: jax.Array | None  # (N, 3) N, its dashpot part (None: no dashpots)
    energy: jax.Array | None  # () J stored (None when not asked for)


class BondFields(NamedTuple):
    """The bond law's parameters as the kernels take them (``bond_fields``): each a
    scalar, or a tuple of one array per family over its box (``per_family``)."""

    kn: Any  # N/m
    zeta: Any  # damping ratio; None without dashpots
    heat: Any = None  # thermal strain alpha_T dT of the rest length; None without


class _Field(NamedTuple):
    """[basis][component] arrays and their padded copies."""

    here: list
    padded: list


def _field(lay: Layout, arrays) -> _Field:
    return _Field(arrays, [[sub.pad(x, lay.periodic) for x in row] for row in arrays])


def _box(lay: Layout, fam: Family) -> tuple:
    """The cells ``c`` (three slices) where family ``fam``'s bond can exist: those
    with ``c + delta`` inside the lattice along every free axis. Evaluating a family
    only there needs no edge mask, and padding the result back (``_unbox``) puts
    the zeros where the bond is missing."""
    box = []
    for k, dk in enumerate(fam.delta):
        n = lay.cells[k]
        if dk == 0 or lay.periodic[k]:
            box.append(slice(0, n))
        else:
            box.append(slice(0, n - 1) if dk > 0 else slice(1, n))
    return tuple(box)


def _unbox(lay: Layout, fam: Family, x):
    """A per-bond scalar over ``_box`` -> the padded (nx+2, ny+2, nz+2) array, zero
    where the bond does not exist, wrapped on periodic axes: its window at offset 0
    is the value at the i end and at ``-delta`` the value at the j end."""
    box = _box(lay, fam)
    for k in range(3):
        if lay.periodic[k]:
            width = [(0, 0)] * 3
            width[k] = (1, 1)
            x = jnp.pad(x, width, mode="wrap")
    width = [(0, 0) if lay.periodic[k] else (box[k].start + 1, lay.cells[k] - box[k].stop + 1)
             for k in range(3)]
    return jnp.pad(x, width) if any(w != (0, 0) for w in width) else x


@functools.lru_cache(maxsize=32)
def _bond_tables(config) -> tuple:
    """For each family (``Layout.families`` order), an int32 array over its box: the
    index, in the config's bond order, of the family's bond at each cell, and
    ``n_bonds`` where the bond does not exist (an empty end on a partial lattice).
    Host side, once per config."""
    lay = layout(config)
    n, n_bonds = config.n_particles, config.n_bonds
    i, j = config.bond_i.astype(np.int64), config.bond_j.astype(np.int64)
    keys = np.minimum(i, j) * (n + 1) + np.maximum(i, j)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    grid = lay.particle_of_site.astype(np.int64).reshape((4,) + lay.cells)
    tables = []
    for fam in lay.families:
        box = _box(lay, fam)
        p_i = grid[fam.i][box]
        # (the roll wraps a periodic axis; on a free one the box keeps c + delta in)
        p_j = np.roll(grid[fam.j], [-d for d in fam.delta], axis=(0, 1, 2))[box]
        key = np.minimum(p_i, p_j) * (n + 1) + np.maximum(p_i, p_j)
        at = np.minimum(np.searchsorted(sorted_keys, key), n_bonds - 1)
        found = (p_i < n) & (p_j < n) & (sorted_keys[at] == key)
        tables.append(np.where(found, order[at], n_bonds).astype(np.int32))
    listed = np.concatenate([t.ravel() for t in tables])
    # Every bond in exactly one family (what ``layout`` checked, from the other end).
    assert np.array_equal(np.sort(listed[listed < n_bonds]), np.arange(n_bonds))
    return tuple(tables)


def per_family(config, value, dtype):
    """A bond parameter, () or (B,) in the config's bond order, as the kernels take
    it: a scalar as it is; an array as one array per family over its box, 1.0 where
    the bond does not exist (every kernel masks those cells; a positive value keeps
    the derivative of ``sqrt(m* k)`` finite there)."""
    x = jnp.asarray(value, dtype)
    if x.ndim == 0:
        return x
    padded = jnp.concatenate([x, jnp.ones((1,), dtype)])
    return tuple(padded[table] for table in _bond_tables(config))


def bond_fields(config, params, dtype) -> BondFields:
    """``params["kn"]`` and, with dashpots, ``params["damping"]``, with thermal
    strain ``alpha_T dT`` (``_heat``), for the kernels."""
    zeta = None
    if getattr(config, "dashpots", True):
        zeta = per_family(config, params["damping"], dtype)
    return BondFields(per_family(config, params["kn"], dtype), zeta,
                      _heat(config, params, dtype))


def _heat(config, params, dtype):
    """The bonds' thermal strain as the kernels take it, or None without."""
    if not getattr(config, "thermal_strain", False):
        return None
    return per_family(config, thermal_strain(config, params), dtype)


def _of(x, k: int):
    """Family ``k``'s part of a ``per_family`` value."""
    return x[k] if isinstance(x, tuple) else x


def _bonded(lay: Layout, fam: Family, occ, box):
    """1.0 over the box where both ends are occupied; None for a full block (every
    bond in the box exists). ``occ`` is the occupancy ``_Field``."""
    if occ is None:
        return None
    return occ.here[fam.i][0][box] * sub.read(occ.padded[fam.j][0], fam.delta)[box]


def _occupancy(lay: Layout, dtype):
    """The occupancy as a ``_Field`` (None for a full block, which needs none)."""
    if lay.compact:
        return None
    return _field(lay, [[jnp.asarray(lay.occupancy[b], dtype)] for b in range(4)])


def _masked(x, bonded):
    return x if bonded is None else x * bonded


def _geometry(lay: Layout, u: _Field, fam: Family, box):
    """sep (3 arrays), dist and stretch 2 e.du + du.du of family ``fam`` over its
    box. (No guard against dist = 0: a bond collapsed to a point is a blown-up run,
    which the run's NaN guard names; the guard cost 15 % of the step.)"""
    du = [sub.read(u.padded[fam.j][c], fam.delta)[box] - u.here[fam.i][c][box]
          for c in range(3)]
    sep = [du[c] + fam.ref[c] for c in range(3)]
    dist = jnp.sqrt(sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2])
    stretch = sum(2.0 * fam.ref[c] * du[c] + du[c] * du[c] for c in range(3))
    return sep, dist, stretch


def _apply(lay: Layout, u, fam: Family, padded_scale, out, rest: bool = True):
    """Add ``scale * sep`` of family ``fam`` to basis i and its reaction to basis j.

    ``sep = u_j - u_i + e`` (``rest=False``: without the rest vector ``e``, for a
    cotangent). ``padded_scale`` (from ``_unbox``) is materialised once per family;
    the separations are re-read from the field at each end (cheap slices), so that
    each end's sum stays one elementwise pass."""
    back = tuple(-a for a in fam.delta)
    scale_i = sub.read(padded_scale, (0, 0, 0))
    scale_j = sub.read(padded_scale, back)
    for c in range(3):
        e = fam.ref[c] if rest else 0.0
        sep_i = sub.read(u.padded[fam.j][c], fam.delta) - u.here[fam.i][c] + e
        out[fam.i][c] = out[fam.i][c] + scale_i * sep_i
        sep_j = u.here[fam.j][c] - sub.read(u.padded[fam.i][c], back) + e
        out[fam.j][c] = out[fam.j][c] - scale_j * sep_j


def _zeros(lay: Layout, dtype):
    return [[jnp.zeros(lay.cells, dtype) for _ in range(3)] for _ in range(4)]


def _spring_scale(lay: Layout, u: _Field, fam: Family, occ, heat=None):
    """Over the family's box: sep, dist and ``1 - d'/r`` (as stretch / (r (r + d)),
    free of cancellation, less ``d heat / r``: the rest length ``d' = d (1 + heat)``
    with the family's thermal strain ``heat``, or ``d`` for None), zero where the
    bond does not exist."""
    box = _box(lay, fam)
    sep, dist, stretch = _geometry(lay, u, fam, box)
    d = lay.spacing
    if heat is not None:
        stretch = stretch - heat * d * (dist + d)
    iso = _masked(stretch, _bonded(lay, fam, occ, box)) / (dist * (dist + d))
    return sep, dist, iso


def elastic_energy(config, params, disp) -> jax.Array:
    """Stored bond energy, J, at displacement ``disp`` (N, 3): the ``energy`` of
    ``bond_forces`` (the step leaves it to the observer, see
    ``dshaft.mechanics.energy``), each bond counted once (one family each)."""
    lay = layout(config)
    dtype = disp.dtype
    kn = per_family(config, params["kn"], dtype)
    heat = _heat(config, params, dtype)
    u = _field(lay, to_sub(lay, disp))
    occ = _occupancy(lay, dtype)
    total = jnp.zeros((), dtype)
    for k, fam in enumerate(lay.families):
        box = _box(lay, fam)
        _, dist, stretch = _geometry(lay, u, fam, box)
        overlap = stretch / (dist + lay.spacing)
        if heat is not None:
            overlap = overlap - _of(heat, k) * lay.spacing
        stored = _masked(overlap * overlap, _bonded(lay, fam, occ, box))
        total = total + jnp.sum(kn[k] * stored if isinstance(kn, tuple) else stored)
    return 0.5 * (total if isinstance(kn, tuple) else kn * total)


def _spring_forces(lay: Layout, kn, heat, u):
    """Spring bond forces [basis][component] from displacement arrays (``kn`` a
    scalar or ``per_family`` arrays, ``heat`` the thermal strain likewise or None),
    with a hand-written reverse pass: the transpose of the bond law is the same
    stencil applied to the cotangent (each bond's stiffness matrix is symmetric),
    one pass instead of the autodiff transpose of every slice and product."""
    dtype = u[0][0].dtype

    def forward(kn, heat, u):
        u = _field(lay, u)
        occ = _occupancy(lay, dtype)
        out = _zeros(lay, dtype)
        for k, fam in enumerate(lay.families):
            _, _, iso = _spring_scale(lay, u, fam, occ, _of(heat, k))
            # kn (1 - d'/r) sep
            _apply(lay, u, fam, _unbox(lay, fam, _of(kn, k) * iso), out)
        return sub.tuples(out)

    # Every array goes in as an argument: a custom_vjp must not close over tracers.
    @jax.custom_vjp
    def springs(kn, heat, u):
        return forward(kn, heat, u)

    def fwd(kn, heat, u):
        return forward(kn, heat, u), (kn, heat, u)

    def bwd(res, g):
        # f_i = kn phi(sep), f_j = -kn phi(sep), sep = u_j - u_i + e, with the rest
        # length d' = d (1 + heat) and d phi / d sep = K = (1 - d'/r) I
        # + d' sep sep^T / r^3 (symmetric), so u_bar_i += kn K dg and
        # u_bar_j -= kn K dg, dg = g_j - g_i; kn_bar = -(1 - d'/r) sep . dg and
        # heat_bar = kn d sep . dg / r per bond (summed for a scalar).
        kn, heat, u = res
        u, g = _field(lay, u), _field(lay, g)
        occ = _occupancy(lay, dtype)
        u_bar = _zeros(lay, dtype)
        kn_bar, heat_bar = [], []
        for k, fam in enumerate(lay.families):
            box = _box(lay, fam)
            heat_f = _of(heat, k)
            sep, dist, iso = _spring_scale(lay, u, fam, occ, heat_f)
            dg = [sub.read(g.padded[fam.j][c], fam.delta)[box] - g.here[fam.i][c][box]
                  for c in range(3)]
            bonded = _bonded(lay, fam, occ, box)
            sep_dg = sep[0] * dg[0] + sep[1] * dg[1] + sep[2] * dg[2]
            rest = lay.spacing if heat is None else lay.spacing * (1.0 + heat_f)
            aniso = _masked(rest * sep_dg, bonded) / (dist * dist * dist)
            kn_bar.append(-(iso * sep_dg))  # (zero where the bond does not exist)
            kn_f = _of(kn, k)
            if heat is not None:
                heat_bar.append(_masked(kn_f * lay.spacing * sep_dg, bonded) / dist)
            # kn K dg = kn iso dg + kn aniso sep at each end (sep, dg both flip sign).
            _apply(lay, g, fam, _unbox(lay, fam, kn_f * iso), u_bar, rest=False)
            _apply(lay, u, fam, _unbox(lay, fam, kn_f * aniso), u_bar)
        return (_like(kn, kn_bar), None if heat is None else _like(heat, heat_bar),
                sub.tuples(u_bar))

    springs.defvjp(fwd, bwd)
    return springs(kn, heat, sub.tuples(u))


def _like(value, per_family_parts):
    """A cotangent shaped as ``value``: the per-family parts as a tuple, or their
    sum for a scalar."""
    if isinstance(value, tuple):
        return tuple(per_family_parts)
    return sum(jnp.sum(x) for x in per_family_parts)


def sub_forces(lay: Layout, bonds: BondFields, u, w, m):
    """Bond forces on the sub-lattices: ``bonds`` from ``bond_fields``, ``u``/``w``
    [basis][component] displacement and velocity arrays (``w`` None: springs
    only), ``m`` the mass: a scalar, or [basis] arrays (any positive value on empty
    sites). Returns (force, damping) as [basis][component] arrays, damping None
    without dashpots."""
    dtype = u[0][0].dtype
    kn, zeta, heat = bonds
    if w is None:
        # Springs only: the kernel with the hand-written reverse pass.
        return _spring_forces(lay, kn, heat, u), None
    u, w = _field(lay, u), _field(lay, w)
    occ = _occupancy(lay, dtype)
    per_site = isinstance(m, (list, tuple))
    per_bond = isinstance(kn, tuple) or isinstance(zeta, tuple)
    if per_site:
        m = _field(lay, [[x] for x in m])
    elif not per_bond:
        c_damp = 2.0 * zeta * jnp.sqrt(0.5 * m * kn)
    force, damp = _zeros(lay, dtype), _zeros(lay, dtype)
    for k, fam in enumerate(lay.families):
        kn_f, zeta_f = _of(kn, k), _of(zeta, k)
        box = _box(lay, fam)
        sep, dist, iso = _spring_scale(lay, u, fam, occ, _of(heat, k))
        bonded = _bonded(lay, fam, occ, box)
        # The normal force k eps + C v_approach of the bond (5.26, 5.28), per unit
        # of sep on the i end; v_approach = -rel / dist.
        rel = sum((sub.read(w.padded[fam.j][c], fam.delta)[box] - w.here[fam.i][c][box])
                  * sep[c] for c in range(3))
        if per_site:
            m_i = m.here[fam.i][0][box]
            m_j = sub.read(m.padded[fam.j][0], fam.delta)[box]
            if bonded is None:
                reduced = m_i * m_j / (m_i + m_j)
            else:
                # Where the bond does not exist an end reads as mass 0: keep the
                # square root (and its derivative) away from 0 there.
                reduced = jnp.where(bonded > 0, m_i * m_j / jnp.where(
                    bonded > 0, m_i + m_j, 1.0), 1.0)
            c_damp = 2.0 * zeta_f * jnp.sqrt(reduced * kn_f)
        elif per_bond:
            c_damp = 2.0 * zeta_f * jnp.sqrt(0.5 * m * kn_f)
        d_scale = _masked(c_damp * rel, bonded) / (dist * dist)
        _apply(lay, u, fam, _unbox(lay, fam, kn_f * iso + d_scale), force)
        _apply(lay, u, fam, _unbox(lay, fam, d_scale), damp)
    return sub.tuples(force), sub.tuples(damp)


def bond_forces(config, params, disp, vel, mass, energy: bool = True) -> StencilOutput:
    """Total bond force per particle, (N, 3), its dashpot part and the stored energy.

    ``disp``/``vel`` (N, 3) m and m/s from the reference lattice; ``mass`` (N,) kg.
    Agrees with ``bonds.bond_forces`` summed over bonds to round-off. Dashpots are
    traced only when ``config.dashpots``. ``energy=False`` leaves the energy out
    (``energy`` is then None; ``elastic_energy`` gives it).
    """
    lay = layout(config)
    dtype = disp.dtype
    e_total = elastic_energy(config, params, disp) if energy else None
    dashpots = getattr(config, "dashpots", True)
    w = to_sub(lay, vel) if dashpots else None
    m = jnp.asarray(params["mass"], dtype)
    if dashpots and jnp.ndim(params["mass"]) != 0:
        m = scalar_to_sub(lay, mass.astype(dtype))
    force, damp = sub_forces(lay, bond_fields(config, params, dtype), to_sub(lay, disp),
                             w, m)
    return StencilOutput(from_sub(lay, force), None if damp is None else from_sub(lay, damp),
                         e_total)
