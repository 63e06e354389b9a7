"""The regular-lattice fast path: bond forces from array slices on a dense grid.

On an FCC lattice of orientation "100" every node sits on an integer site of a
cubic grid of half-cells (``a/2 = d/sqrt 2``, ``dshaft.lattice``), and its 12 bonds
point to the sites at the 12 fixed offsets ``NEIGHBOUR_VECTORS``. So instead of
gathering both ends of every bond and scattering the forces back (the generic path
in ``dshaft.contacts.bonds``), the displacements are laid once per step on the
dense grid (half of its sites, those of odd coordinate sum, stay empty), padded by
one site (wrapped on periodic axes), and each site sums its 12 bond forces from 12
shifted slices: no scatter, and every slice is a contiguous read. Each bond is
evaluated from both ends, which costs arithmetic but no memory traffic.

The law is the one of ``bonds.bond_forces`` without shear and breakage:
``N = k_n (d - |x_j - x_i|) + C v_approach``, ``C = 2 zeta sqrt(m* k_n)`` (seed
eqs. 5.26 and 5.28), force on i ``-N n_ij``. It applies (``applicable``) when the
config is a bonded "100" lattice whose bond table is exactly every nearest-
neighbour pair of its nodes (periodic wraps included), with no shear springs, no
rotations and no breakage, and (``supports``) when ``kn`` and ``damping`` are
scalars (a per-bond array takes the generic path). Both are static decisions:
they depend on the config and on parameter shapes only, so the compiled step
holds one path or the other, never both.

Cost (issue 5): a full block whose particles are in lexicographic site order (every
``fcc_block``) maps to the grid by interleaving (``Layout.checker``), with no gather
per step and no scatter in its transpose. The step leaves the stored energy to the
observer (``elastic_energy``, called by ``integrate.energies``): it was a third of
the step. Without dashpots the bond forces carry a hand-written reverse pass
(``_spring_forces``), the same 12-slice stencil applied to the cotangent, instead of
the autodiff transpose of every slice, pad and product.
"""

from __future__ import annotations

import contextlib
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.lattice import NEIGHBOUR_VECTORS, SQRT2

_ENABLED = True


@contextlib.contextmanager
def disabled():
    """Within this block newly traced steps use the generic gather/scatter path.

    For benchmarks and tests that compare the two paths; steps already compiled
    keep the path they were traced with.
    """
    global _ENABLED
    old, _ENABLED = _ENABLED, False
    try:
        yield
    finally:
        _ENABLED = old


class Layout(NamedTuple):
    """Where each particle sits on the dense grid (all numpy, static)."""

    shape: tuple  # (Gx, Gy, Gz) grid sites
    periodic: tuple  # three bools
    site_of_particle: np.ndarray  # (N,) flat site index of each particle
    particle_of_site: np.ndarray  # (G,) particle index, N for an empty site
    occupied_padded: np.ndarray  # (Gx+2, Gy+2, Gz+2) 1.0 where a node sits
    unit: float  # half-cell edge d/sqrt2, m
    spacing: float  # rest length d, m
    # Parity of x+y+z of the occupied sites when the particles are exactly those
    # sites in lexicographic order (a full block, Gz even): then the (N, ...)
    # particle array is the (Gx, Gy, Gz/2, ...) compact checkerboard and the grid
    # is built by interleaving, with no gather. None: use the index tables.
    checker: int | None = None


class StencilOutput(NamedTuple):
    force: jax.Array  # (N, 3) N, total bond force on each particle
    damping: jax.Array | None  # (N, 3) N, its dashpot part (None: no dashpots)
    energy: jax.Array  # () J stored


def applicable(config) -> bool:
    """Whether the config's bond forces can take the stencil path (static)."""
    if not _ENABLED or getattr(config, "kind", "mechanics") != "mechanics":
        return False
    if not config.n_bonds or config.shear or config.rotations or config.breakage:
        return False
    if config.orientation != "100":
        return False
    return layout(config) is not None


def supports(config, params) -> bool:
    """Whether the parameter shapes suit the stencil (static: shapes only)."""
    n = config.n_particles
    if jnp.ndim(params["kn"]) != 0 or jnp.ndim(params["damping"]) != 0:
        return False
    return jnp.shape(params["mass"]) in ((), (n,))


@functools.lru_cache(maxsize=32)
def layout(config) -> Layout | None:
    """The dense-grid layout of a config, or None when its bonds are not a full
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
    shape = tuple(int(s) for s in q.max(0) + 1)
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
    # int32 indices work the same with and without jax_enable_x64.
    particle_of_site = np.full(int(np.prod(shape)), len(q), np.int32)
    particle_of_site[flat] = np.arange(len(q))
    flat = flat.astype(np.int32)
    occ_padded = _pad_np(occupied.astype(np.float64), periodic)
    checker = None
    parity = q.sum(1) % 2
    if shape[2] % 2 == 0 and 2 * len(q) == n_sites:
        # Every site of one parity is occupied; the order must be lexicographic.
        if np.array_equal(flat, np.flatnonzero(occupied.ravel())):
            checker = int(parity[0])
    return Layout(shape, tuple(periodic), flat, particle_of_site, occ_padded, unit, d,
                  checker)


def _pad_np(x, periodic):
    for k in range(3):
        width = [(0, 0)] * x.ndim
        width[k] = (1, 1)
        x = np.pad(x, width, mode="wrap" if periodic[k] else "constant")
    return x


def _pad(x, periodic):
    """Pad the three leading (grid) axes by one site, wrapping periodic axes."""
    for k in range(3):
        if periodic[k]:
            width = [(0, 0)] * x.ndim
            width[k] = (1, 1)
            x = jnp.pad(x, width, mode="wrap")
    # One constant pad for all the other axes (one pass over the grid, not three).
    width = [(0, 0) if k >= 3 or periodic[k] else (1, 1) for k in range(x.ndim)]
    return jnp.pad(x, width) if any(w != (0, 0) for w in width) else x


def _even_columns(lay: Layout):
    """(Gx, Gy, 1) bool: columns whose occupied sites have even z (checker layout)."""
    gx, gy, _ = lay.shape
    xy = np.add.outer(np.arange(gx), np.arange(gy))
    return ((lay.checker - xy) % 2 == 0)[:, :, None]


def to_grid(lay: Layout, values):
    """(N, ...) particle values -> (Gx, Gy, Gz, ...) grid, zeros on empty sites."""
    if lay.checker is not None:
        # Interleave the compact checkerboard with zeros: no gather (and no
        # scatter in its transpose under jax.grad).
        gx, gy, gz = lay.shape
        rest = values.shape[1:]
        compact = values.reshape((gx, gy, gz // 2) + rest)
        mask = _even_columns(lay).reshape((gx, gy, 1) + (1,) * len(rest))
        pairs = [jnp.where(mask, compact, 0), jnp.where(mask, 0, compact)]
        return jnp.stack(pairs, axis=3).reshape(lay.shape + rest)
    pad = jnp.zeros((1,) + values.shape[1:], values.dtype)
    grid = jnp.concatenate([values, pad])[lay.particle_of_site]
    return grid.reshape(lay.shape + values.shape[1:])


def from_grid(lay: Layout, grid):
    """(Gx, Gy, Gz, ...) grid -> (N, ...) particle values."""
    if lay.checker is not None:
        gx, gy, gz = lay.shape
        rest = grid.shape[3:]
        pairs = grid.reshape((gx, gy, gz // 2, 2) + rest)
        mask = _even_columns(lay).reshape((gx, gy, 1) + (1,) * len(rest))
        compact = jnp.where(mask, pairs[:, :, :, 0], pairs[:, :, :, 1])
        return compact.reshape((-1,) + rest)
    flat = grid.reshape((-1,) + grid.shape[3:])
    return flat[lay.site_of_particle]


def elastic_energy(config, params, disp) -> jax.Array:
    """Stored bond energy, J, at displacement ``disp`` (N, 3): the ``energy`` of
    ``bond_forces`` alone (the step leaves it to the observer, see
    ``integrate.energies``), each bond counted once (the first six offsets)."""
    lay = layout(config)
    dtype = disp.dtype
    kn = jnp.asarray(params["kn"], dtype)
    inner = tuple(slice(1, 1 + n) for n in lay.shape)
    u = [_pad(to_grid(lay, disp[:, c]), lay.periodic) for c in range(3)]
    u_here = [x[inner] for x in u]
    occ_pad = jnp.asarray(lay.occupied_padded, dtype)
    energy = jnp.zeros(lay.shape, dtype)
    for v in NEIGHBOUR_VECTORS[:6]:
        sl, ref = _offsets(lay, v)
        _, _, overlap = _spring_geometry(lay, u, u_here, sl, ref)
        energy = energy + occ_pad[sl] * overlap * overlap
    return 0.5 * kn * jnp.sum(energy)


def _offsets(lay: Layout, v):
    """The shifted slice of the padded grid that holds the neighbour at offset v,
    and the rest separation v * a/2 as three floats."""
    sl = tuple(slice(1 + v[k], 1 + v[k] + n) for k, n in enumerate(lay.shape))
    return sl, [float(v[c] * lay.unit) for c in range(3)]


def _spring_geometry(lay: Layout, u, u_here, sl, ref):
    """sep (3 grids), dist, overlap of the bond at one offset (as ``bond_forces``)."""
    du = [u[c][sl] - u_here[c] for c in range(3)]
    sep = [du[c] + ref[c] for c in range(3)]
    sq = sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2]
    dist = jnp.sqrt(jnp.where(sq > 0, sq, 1.0))
    stretch = sum(2.0 * ref[c] * du[c] + du[c] * du[c] for c in range(3))
    return sep, dist, -stretch / (dist + lay.spacing)


def _spring_forces(lay: Layout, occ_pad, kn, grid_u):
    """Spring bond forces (3 grids) from displacement grids, with a hand-written
    reverse pass: the transpose of the bond law is the same 12-slice stencil
    applied to the cotangent (the bond stiffness matrices are symmetric), one
    pass instead of the autodiff transpose of every slice and product."""
    inner = tuple(slice(1, 1 + n) for n in lay.shape)

    def forward(kn, grid_u, occ_pad):
        u = [_pad(x, lay.periodic) for x in grid_u]
        u_here = [x[inner] for x in u]
        force = [jnp.zeros(lay.shape, kn.dtype) for _ in range(3)]
        for v in NEIGHBOUR_VECTORS:
            sl, ref = _offsets(lay, v)
            du = [u[c][sl] - u_here[c] for c in range(3)]
            sep = [du[c] + ref[c] for c in range(3)]
            sq = sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2]
            dist = jnp.sqrt(jnp.where(sq > 0, sq, 1.0))
            stretch = sum(2.0 * ref[c] * du[c] + du[c] * du[c] for c in range(3))
            # kn * overlap / dist with overlap = -stretch / (dist + d): one division.
            scale = (-kn) * stretch * occ_pad[sl] / (dist * (dist + lay.spacing))
            force = [force[c] - scale * sep[c] for c in range(3)]
        return tuple(force)

    # Every array goes in as an argument: a custom_vjp must not close over tracers.
    @jax.custom_vjp
    def springs(kn, grid_u, occ_pad):
        return forward(kn, grid_u, occ_pad)

    def fwd(kn, grid_u, occ_pad):
        return forward(kn, grid_u, occ_pad), (kn, grid_u, occ_pad)

    def bwd(res, g):
        # f_s = sum_v phi(sep_v), sep_v = u_{s+v} - u_s + e_v, phi(-sep) = -phi(sep):
        # u_bar_s = sum_v K_v (g_{s+v} - g_s), K = kn [(1 - d/r) I + d sep sep^T / r^3].
        kn, grid_u, occ_pad = res
        u = [_pad(x, lay.periodic) for x in grid_u]
        u_here = [x[inner] for x in u]
        gp = [_pad(x, lay.periodic) for x in g]
        u_bar = [jnp.zeros(lay.shape, kn.dtype) for _ in range(3)]
        kn_bar = jnp.zeros(lay.shape, kn.dtype)
        for v in NEIGHBOUR_VECTORS:
            sl, ref = _offsets(lay, v)
            sep, dist, overlap = _spring_geometry(lay, u, u_here, sl, ref)
            bonded = occ_pad[sl]
            dg = [gp[c][sl] - g[c] for c in range(3)]
            sep_dg = sep[0] * dg[0] + sep[1] * dg[1] + sep[2] * dg[2]
            iso = -overlap * bonded / dist  # 1 - d/r, in the cancellation-free form
            aniso = lay.spacing * bonded * sep_dg / (dist * dist * dist)
            u_bar = [u_bar[c] + iso * dg[c] + aniso * sep[c] for c in range(3)]
            sep_g = sep[0] * g[0] + sep[1] * g[1] + sep[2] * g[2]
            kn_bar = kn_bar + iso * sep_g  # f / kn . g
        u_bar = tuple(kn * x for x in u_bar)
        return jnp.sum(kn_bar).astype(kn.dtype), u_bar, jnp.zeros_like(occ_pad)

    springs.defvjp(fwd, bwd)
    return springs(kn, tuple(grid_u), occ_pad)


def bond_forces(config, params, disp, vel, mass, energy: bool = True) -> StencilOutput:
    """Total bond force per particle, (N, 3), its dashpot part and the stored energy.

    ``disp``/``vel`` (N, 3) m and m/s from the reference lattice; ``mass`` (N,) kg.
    Agrees with ``bonds.bond_forces`` summed over bonds to round-off. Each Cartesian
    component is its own (Gx, Gy, Gz) grid, so that the innermost axis (z) is
    contiguous and the 12 slices vectorise. Dashpots are traced only when
    ``config.dashpots``. ``energy=False`` leaves the energy out (``energy`` is then
    None): it costs about a third of the step and ``elastic_energy`` gives it.
    """
    want_energy = energy
    lay = layout(config)
    dtype = disp.dtype
    kn = jnp.asarray(params["kn"], dtype)
    inner = tuple(slice(1, 1 + n) for n in lay.shape)

    def padded(values):
        return _pad(to_grid(lay, values), lay.periodic)

    u = [padded(disp[:, c]) for c in range(3)]
    u_here = [x[inner] for x in u]
    occ_pad = jnp.asarray(lay.occupied_padded, dtype)
    dashpots = getattr(config, "dashpots", True)
    if not dashpots:
        # Springs only: the kernel with the hand-written reverse pass.
        force = _spring_forces(lay, jnp.asarray(lay.occupied_padded, dtype), kn,
                               [to_grid(lay, disp[:, c]) for c in range(3)])
        total = jnp.stack([from_grid(lay, f) for f in force], axis=-1)
        e_total = elastic_energy(config, params, disp) if want_energy else None
        return StencilOutput(total, None, e_total)
    if dashpots:
        zeta = jnp.asarray(params["damping"], dtype)
        w = [padded(vel[:, c]) for c in range(3)]
        w_here = [x[inner] for x in w]
        m_pad = None
        if jnp.ndim(params["mass"]) == 0:
            m_star = 0.5 * jnp.asarray(params["mass"], dtype)
            c_damp = 2.0 * zeta * jnp.sqrt(m_star * kn)
        else:
            m_pad = padded(mass.astype(dtype))
            m_here = m_pad[inner]
        damp = [jnp.zeros(lay.shape, dtype) for _ in range(3)]
    force = [jnp.zeros(lay.shape, dtype) for _ in range(3)]
    energy = jnp.zeros(lay.shape, dtype)
    for index, v in enumerate(NEIGHBOUR_VECTORS):
        # Phase 1: the neighbour at offset v, read as a shifted slice.
        sl, ref = _offsets(lay, v)
        sep, dist, overlap = _spring_geometry(lay, u, u_here, sl, ref)
        bonded = occ_pad[sl]
        # Phase 2: the normal force k eps (+ C v_approach) of the bond (5.26, 5.28).
        scale = kn * overlap * bonded / dist
        if dashpots:
            rel = sum((w[c][sl] - w_here[c]) * sep[c] for c in range(3))
            if m_pad is not None:
                m_nb = m_pad[sl]
                m_red = m_here * m_nb / jnp.where(bonded > 0, m_here + m_nb, 1.0)
                c_damp = 2.0 * zeta * jnp.sqrt(m_red * kn)
            # -C v_approach n with v_approach = -rel/dist, per unit of sep.
            d_scale = -c_damp * rel * bonded / (dist * dist)
            damp = [damp[c] - d_scale * sep[c] for c in range(3)]
        # Phase 3: force on this site, -N n; each bond is seen from both ends.
        force = [force[c] - scale * sep[c] for c in range(3)]
        if want_energy and index < 6:  # the first six offsets list every bond once
            energy = energy + bonded * overlap * overlap
    e_total = 0.5 * kn * jnp.sum(energy) if want_energy else None
    damping = None
    if dashpots:
        force = [force[c] + damp[c] for c in range(3)]
        damping = jnp.stack([from_grid(lay, f) for f in damp], axis=-1)
    total = jnp.stack([from_grid(lay, f) for f in force], axis=-1)
    return StencilOutput(total, damping, e_total)
