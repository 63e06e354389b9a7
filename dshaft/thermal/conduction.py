"""Heat conduction through the FCC thermal-resistance network (PHYSICS.md section 3).

A bond between nodes i and j (spacing d) conducts, W/K,

    G_ij = w_ij (d / (2 sqrt 2)) 2 k_i k_j / (k_i + k_j)

(series, i.e. harmonic-mean, conductivity across materials; with one material
``G = k d/(2 sqrt 2)`` reproduces the continuum, since ``sum_j e_j e_j^T = 4 d^2 I``
over the 12 bond vectors), and carries ``G_ij (T_j - T_i)`` into node i.
``w_ij`` is 1 for a bond between two nodes of the domain, halved for each
insulated symmetry plane the bond lies in (``geometry``), 0 otherwise.

One formulation: each bond is held once, at its end p, along one of the six
``HALF_VECTORS`` h (the other end at p + h), so ``G`` is a (6, *grid shape) array
and the net flow into p is

    sum_b  G_b[p] (T[p + h_b] - T[p])  +  G_b[p - h_b] (T[p - h_b] - T[p]),

the 12 neighbours in ``NEIGHBOUR_VECTORS`` order. Every term is a static shifted
window of an array padded by one site (``dshaft.lattice.sublattice.pad``/``read``,
the helpers the mechanics stencil uses), which XLA fuses into one pass over the
grid. A bond's two contributions are exact negatives in floating point (same G,
negated difference), so the network conserves heat to summation round-off.

The thermal grid is dense over the half-cell sites (``geometry``: node (i, j, k)
with i + j + k even; the odd sites are holes with zero weight): ``conduction``,
``conductances`` and ``bond_flow`` work on that layout (the scene's, and the
reference the tests hold the packed kernels to). A compiled chunk computes on the
four simple-cubic sub-lattices instead (``dshaft.thermal.packed``, no holes: half
the memory traffic): ``sublattice_conductances`` and ``sublattice_flow`` form the
same G and the same 12 terms per site in the same order, so the packed flow equals
the dense one to round-off (an ulp where XLA contracts a product and a sum into
one fused multiply-add in one program and not in the other).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.lattice import HALF_VECTORS, NEIGHBOUR_VECTORS, SQRT2
from dshaft.lattice.sublattice import pad, read
from dshaft.thermal.config import Geometry, plane_factors
from dshaft.thermal.geometry import Grid
from dshaft.thermal.packed import BACKWARD, FORWARD

ORIGIN = (0, 0, 0)


def _plane_factor(planes, v):
    """Product of the symmetry-plane factors of the axes a bond along v lies in."""
    f = 1.0
    for a, comp in enumerate(v):
        if comp == 0:
            f = f * planes[a].reshape([-1 if b == a else 1 for b in range(3)])
    return f


def bond_weights(grid: Grid, node, planes, table=None) -> list:
    """The six (*shape) weights ``w`` of the bonds from each site along
    ``HALF_VECTORS``: the grid's bond table ``table`` (the device copy of
    ``grid.bond_weight``, given for cut-cell grids, whose weights are face
    fractions), else node * neighbour node * symmetry-plane factors (the staircase
    table, formed from the small node and plane arrays)."""
    if table is not None:
        return [table[b] for b in range(len(HALF_VECTORS))]
    node_pad = pad(node, grid.periodic)
    return [node * read(node_pad, v) * _plane_factor(planes, v) for v in HALF_VECTORS]


def bond_factors(grid: Grid, geom: Geometry) -> jax.Array:
    """(6, *padded shape) static factor ``w_ij d/sqrt 2`` of the bond from each site
    along ``HALF_VECTORS[b]``, padded as the fields (wrapped on periodic axes)."""
    # A Python float, so that the factors keep the dtype of ``geom`` (numpy's
    # float64 scalar would promote float32 arrays under jax_enable_x64).
    scale = float(2.0 * grid.spacing / (2.0 * SQRT2))
    weights = bond_weights(grid, geom.node, geom.planes, geom.bond_weight)
    return jnp.stack([pad(w * scale, grid.periodic) for w in weights])


def neighbour_weights(grid: Grid) -> np.ndarray:
    """(12, *shape) bond weights along NEIGHBOUR_VECTORS as the network forms them
    (the bond from p along -h is the one held at p - h); for checks against the
    grid's own bond table ``grid.bond_weight``."""
    w = bond_weights(grid, grid.node.astype(float), plane_factors(grid),
                     grid.bond_weight if grid.cut else None)
    back = [read(pad(wb, grid.periodic), -v) for wb, v in zip(w, HALF_VECTORS)]
    return np.stack([np.asarray(a) for a in w + back])


def surface_conductance(h, area, depth, k):
    """Convective conductance per site, W/K: ``h A`` on a staircase grid
    (``depth`` None: the node on the surface); on a cut-cell one the film in series
    with conduction over the node's signed depth ``delta`` (m) below the surface
    (``dshaft.thermal.cut_cells``): ``h A / (1 + h delta / k)`` for a node inside,
    and for one outside (its temperature the field extrapolated beyond the
    surface, exactly ``h A / (1 - h |delta| / k)``) the first-order form
    ``h A (1 + h |delta| / k)``, which is finite for any h (and matches the inner
    form's value and slope at delta = 0). ``h`` W/(m^2 K), ``area`` m^2, ``k``
    W/(m K) at the node."""
    if depth is None:
        return h * area
    inside = jnp.maximum(depth, 0.0)
    outside = jnp.maximum(-depth, 0.0)
    return h * area * (1.0 + h * outside / k) / (1.0 + h * inside / k)


def conductances(grid: Grid, bonds, k) -> jax.Array:
    """(6, *shape) G of the bonds along HALF_VECTORS, W/K, from k per site
    (W/(m K)) and the padded ``bond_factors``."""
    k_pad = pad(k, grid.periodic)
    out = []
    for b, v in enumerate(HALF_VECTORS):
        k_q = read(k_pad, v)
        out.append(read(bonds[b], ORIGIN) * ((k * k_q) / (k + k_q)))
    return jnp.stack(out)


def padded(g, periodic) -> jax.Array:
    """(6, *shape) conductances padded by one site (wrapped on periodic axes)."""
    return jnp.stack([pad(a, periodic) for a in g])


def conductance_sum(g_pad) -> jax.Array:
    """sum_j G_ij per site, W/K, from padded conductances (NEIGHBOUR_VECTORS order)."""
    total = read(g_pad[0], ORIGIN)
    for b in range(1, len(HALF_VECTORS)):
        total = total + read(g_pad[b], ORIGIN)
    for b, v in enumerate(HALF_VECTORS):
        total = total + read(g_pad[b], -v)
    return total


def bond_flow(g_pad, t_pad, temperature) -> jax.Array:
    """sum over NEIGHBOUR_VECTORS of G (T_q - T_p), W, in one pass: G of the bond
    p -> p + h read at p, of p -> p - h at p - h; ``g_pad`` and ``t_pad`` are
    padded by one site around ``temperature``'s sites."""
    total = jnp.zeros_like(temperature)
    for b, v in enumerate(HALF_VECTORS):
        total = total + read(g_pad[b], ORIGIN) * (read(t_pad, v) - temperature)
    for b, v in enumerate(HALF_VECTORS):
        total = total + read(g_pad[b], -v) * (read(t_pad, -v) - temperature)
    return total


def _window(padded_array, offset, shape):
    """The ``shape`` window of a padded array whose first site is ``offset``."""
    start = tuple(1 + int(o) for o in offset)
    stop = tuple(s + n for s, n in zip(start, shape))
    return jax.lax.slice(padded_array, start, stop)


def conduction(grid: Grid, k, temperature, bonds, conductance=None,
               live=None) -> jax.Array:
    """Net heat flow into each site, W: ``sum_j G_ij (T_j - T_i)`` (module docstring).

    ``bonds``: the padded static bond factors of ``bond_factors``. ``conductance``:
    the padded (6, ...) G formed once per chunk (``conductances``), valid for the
    bonds held outside the static box ``live`` ((lo, hi) per axis, None = empty):
    ``live`` must hold every site where k changes, grown by one site (a bond held
    just below a changed site ends in it). The flow is the one-pass flow of the
    static G plus, in ``live`` grown by one site, the flow of the change of G of
    the bonds held in ``live`` (again pairwise exact negatives).
    Without ``conductance`` (or when the box is everything, or wraps), G is formed
    here from ``k``.
    """
    shape = temperature.shape
    full = tuple((0, n) for n in shape)
    live = None if live is None or any(hi <= lo for lo, hi in live) else live
    if conductance is None or live == full or (live is not None and any(grid.periodic)):
        # G formed here, every step (the box correction below does not wrap).
        live = None
        conductance = padded(conductances(grid, bonds, k), grid.periodic)
    t_pad = pad(temperature, grid.periodic)
    flow = bond_flow(conductance, t_pad, temperature)
    if live is None:
        return flow
    # The change of G where k changes (bonds with an end in the box: from sites in
    # ``live``), and its flow into the sites of ``live`` grown by one.
    k_pad = pad(k, grid.periodic)
    l_lo = tuple(lo for lo, _ in live)
    l_sub = tuple(hi - lo for lo, hi in live)
    region = tuple((max(lo - 1, 0), min(hi + 1, n)) for (lo, hi), n in zip(live, shape))
    r_lo = tuple(lo for lo, _ in region)
    r_sub = tuple(hi - lo for lo, hi in region)
    # dG over ``region`` grown by one (zero outside ``live``), as a "padded" array.
    widths = [(lo - (r - 1), (r + rs + 1) - (lo + ls))
              for lo, ls, r, rs in zip(l_lo, l_sub, r_lo, r_sub)]
    changes = []
    for b, v in enumerate(HALF_VECTORS):
        k_p = _window(k_pad, l_lo, l_sub)
        k_q = _window(k_pad, tuple(lo + int(x) for lo, x in zip(l_lo, v)), l_sub)
        g = _window(bonds[b], l_lo, l_sub) * ((k_p * k_q) / (k_p + k_q))
        changes.append(jnp.pad(g - _window(conductance[b], l_lo, l_sub), widths))
    r_hi = tuple(r + s for r, s in zip(r_lo, r_sub))
    t_region = jax.lax.slice(temperature, r_lo, r_hi)
    t_sub = jax.lax.slice(t_pad, r_lo, tuple(h + 2 for h in r_hi))
    correction = bond_flow(jnp.stack(changes), t_sub, t_region)
    return jax.lax.dynamic_update_slice(
        flow, jax.lax.slice(flow, r_lo, r_hi) + correction, r_lo)


def sublattice_conductances(bonds, k_pad, k) -> jax.Array:
    """(6, 4, *cells) G of the bonds along HALF_VECTORS on the sub-lattices, W/K:
    ``conductances`` in the packed layout. ``bonds``: (6, 4, *cells) bond factors;
    ``k``: (4, *cells) W/(m K), ``k_pad`` the same padded by one cell (a finite
    fill beyond the grid: those bonds' factors are 0)."""
    out = []
    for h in range(len(HALF_VECTORS)):
        per_basis = []
        for b in range(4):
            other, delta = FORWARD[b][h]
            k_q = read(k_pad[other], delta)
            per_basis.append(bonds[h, b] * ((k[b] * k_q) / (k[b] + k_q)))
        out.append(jnp.stack(per_basis))
    return jnp.stack(out)


def sublattice_flow(g_pad, t_pad, temperature) -> jax.Array:
    """``bond_flow`` on the sub-lattices: (4, *cells) net flow, W, from the padded
    (6, 4, ...) conductances and (4, ...) temperatures; per site the same 12 terms
    as ``bond_flow`` in the same order (forward bonds, then backward ones)."""
    out = []
    for b in range(4):
        t_b = temperature[b]
        total = jnp.zeros_like(t_b)
        for h, (other, delta) in enumerate(FORWARD[b]):
            total = total + read(g_pad[h, b], ORIGIN) * (read(t_pad[other], delta)
                                                         - t_b)
        for h, (other, delta) in enumerate(BACKWARD[b]):
            total = total + read(g_pad[h, other], delta) * (read(t_pad[other], delta)
                                                            - t_b)
        out.append(total)
    return jnp.stack(out)
