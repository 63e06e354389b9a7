"""Thermal domains on the FCC lattice: node masks, bonds, symmetry planes, surfaces.

The thermal network uses the FCC lattice of ``dshaft.lattice`` (orientation "100"),
stored densely: node (i, j, k) sits at ``origin + u (i, j, k)`` with ``u = d/sqrt(2)``
(half the cubic cell) and ``i + j + k`` even, exactly the integer rule of
``dshaft.lattice.fcc_box`` (tests check the two agree node by node and bond by bond).
A dense array turns the 12-neighbour sums into shifted array slices, which XLA fuses
into a few passes over memory: the fast path for days-long curing runs.

Symmetry (insulated) planes are mirror planes through a node layer. A node on one
carries half the capacity, and a bond lying in it half the conductance, for each
plane it lies on (exact mirror symmetry: the reduced model reproduces the full one).

Convective surface area per boundary node (PHYSICS.md section 1): a plane with unit
normal n cuts, per unit area, ``rho_n d (e.n)`` bonds of each direction e with e.n > 0
(``rho_n = sqrt(2)/d^3`` nodes per volume). A boundary node with ``m`` bonds missing
towards the air and outward normal ``n`` (estimated as the sum of the missing bonds'
unit vectors) is given ``A = m d^2 / (sqrt(2) S(n))``, ``S(n) = sum_e max(e.n, 0)``
over the 12 directions: exact for planar faces of any orientation (a (001) face gives
``A = d^2``, the area per node of the layer), a staircase average on curved ones.

Curved surfaces (``build_grid(distance_fn=...)``): the boundary nodes are cut cells
(``dshaft.thermal.cut_cells``): capacity, bond and area from the parts of each cell
and face inside the body, the film in series with the node's depth; on the
cylinder of ``dshaft validate`` they take the centre from the staircase's 3-19 %
error to 0.15 % at 10 nodes per radius.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dshaft.errors import InputError
from dshaft.lattice import HALF_VECTORS, NEIGHBOUR_VECTORS, SQRT2, sublattice
from dshaft.thermal import cut_cells

UNIT_VECTORS = NEIGHBOUR_VECTORS / SQRT2  # the 12 unit bond directions


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """A thermal domain on a dense FCC grid (numpy arrays, shape ``shape``).

    node: bool, lattice node inside the domain. weight: node's capacity share of a
    full cell: the symmetry planes' share (1, 1/2, 1/4), times the cell's volume
    fraction inside the body for cut cells (``cut_cells``). bond_weight: (6, *shape)
    weight of the bond from each node along ``HALF_VECTORS[v]`` (0 = no bond, 1/2 in
    a symmetry plane; the face fraction for cut cells). air_area: convective area
    per node, m^2 (already times the symmetry share). fixed: bool, nodes held at a
    fixed temperature. spacing d (m), origin (3,) m, periodic (3 bools).
    air_depth: distance from a convecting node to the body surface, m, in series
    with the film (``conduction.surface_conductance``); None on a staircase grid
    (the surface through the node).
    """

    node: np.ndarray
    weight: np.ndarray
    bond_weight: np.ndarray
    air_area: np.ndarray
    fixed: np.ndarray
    spacing: float
    origin: np.ndarray
    periodic: tuple
    mirror_low: tuple = (False, False, False)
    mirror_high: tuple = (False, False, False)
    air_depth: np.ndarray | None = None

    @property
    def cut(self) -> bool:
        """Whether the boundary nodes are cut cells (``build_grid(distance_fn=)``)."""
        return self.air_depth is not None

    @property
    def shape(self) -> tuple:
        return tuple(self.node.shape)

    @property
    def unit(self) -> float:
        return self.spacing / SQRT2

    def positions(self) -> np.ndarray:
        """(*shape, 3) coordinates of every grid site, m."""
        idx = np.indices(self.shape).transpose(1, 2, 3, 0)
        return self.origin + self.unit * idx

    def node_positions(self) -> np.ndarray:
        """(N, 3) coordinates of the nodes in flat C order, m."""
        return self.positions()[self.node]


def _reflect(q, n, periodic, mirror_low, mirror_high):
    """Integer neighbour index reflected through symmetry planes / wrapped."""
    q = q.copy()
    for a in range(3):
        if periodic[a]:
            q[..., a] %= n[a]
            continue
        if mirror_low[a]:
            q[..., a] = np.abs(q[..., a])
        if mirror_high[a]:
            top = n[a] - 1
            q[..., a] = np.where(q[..., a] > top, 2 * top - q[..., a], q[..., a])
    return q


def surface_area(missing: np.ndarray, spacing: float) -> np.ndarray:
    """Area per node from its missing-bond indicator (..., 12) (module docstring)."""
    m = missing.sum(-1)
    normal = missing @ UNIT_VECTORS
    norm = np.linalg.norm(normal, axis=-1, keepdims=True)
    normal = np.where(norm > 1e-12, normal / np.where(norm > 0, norm, 1.0), 0.0)
    s = np.maximum(normal @ UNIT_VECTORS.T, 0.0).sum(-1)
    return np.where(m > 0, m * spacing**2 / (SQRT2 * np.where(s > 0, s, 1.0)), 0.0)


def _plane_share(shape, mirror_low, mirror_high, along=None) -> np.ndarray:
    """(*shape) share left by the symmetry planes: 1/2 per plane a site lies on,
    over all axes (a node), or over the axes a bond ``along`` lies in (a bond)."""
    share = np.ones(shape)
    for a in range(3):
        if along is not None and along[a] != 0:
            continue
        for on, layer in ((mirror_low[a], 0), (mirror_high[a], shape[a] - 1)):
            if on:
                sl = [slice(None)] * 3
                sl[a] = layer
                share[tuple(sl)] *= 0.5
    return share


def build_grid(spacing, origin, shape, inside_fn=None, air_fn=None, fixed_fn=None,
               periodic=(False, False, False), mirror_low=(False, False, False),
               mirror_high=(False, False, False), distance_fn=None) -> Grid:
    """A domain on the FCC grid.

    Staircase (``distance_fn`` None): inside_fn(pos (M,3)) -> bool: the full
    (unreduced) domain. air_fn(pos) -> bool: points outside it that are air
    (convective surfaces).

    Cut cells: distance_fn(pos (M,3)) -> (M,) signed distance to the body's surface,
    m, negative inside, for the whole (unreduced, mirrored) body: the boundary nodes
    follow the surface (``dshaft.thermal.cut_cells``) and all of it convects;
    inside_fn and air_fn are not used. The body with its cut cells must lie inside
    the grid but across symmetry planes and periodic axes (``InputError``).

    fixed_fn(idx (M,3) int, pos) -> bool: nodes held at the far-field temperature.
    mirror_low/high: a symmetry plane through the first/last layer of each axis.
    """
    shape = tuple(int(s) for s in shape)
    if min(shape) < 1:
        raise InputError(f"domain of {shape} lattice layers is empty; refine spacing")
    if distance_fn is None and (inside_fn is None or air_fn is None):
        raise InputError("build_grid needs inside_fn and air_fn, or distance_fn")
    unit = spacing / SQRT2
    origin = np.asarray(origin, float)
    idx = np.indices(shape).transpose(1, 2, 3, 0)
    pos = origin + unit * idx
    planes = (periodic, mirror_low, mirror_high)
    if distance_fn is None:
        node = (idx.sum(-1) % 2 == 0) & inside_fn(pos.reshape(-1, 3)).reshape(shape)
        if not node.any():
            raise InputError("the thermal domain holds no lattice node; refine spacing")
        weight = np.where(node, _plane_share(shape, mirror_low, mirror_high), 0.0)
        bond_weight = _bond_weights(node, np.ones((6,) + shape), *planes)
        air_area = _staircase_area(node, idx, origin, unit, air_fn, *planes) * weight
        depth = None
    else:
        node, weight, bond_weight, air_area, depth = _cut_grid(
            distance_fn, idx, origin, unit, *planes)
    fixed = np.zeros(shape, bool)
    if fixed_fn is not None:
        fixed = node & fixed_fn(idx.reshape(-1, 3), pos.reshape(-1, 3)).reshape(shape)
    return Grid(node=node, weight=weight, bond_weight=bond_weight, air_area=air_area,
                fixed=fixed, spacing=float(spacing), origin=origin,
                periodic=tuple(bool(p) for p in periodic),
                mirror_low=tuple(bool(m) for m in mirror_low),
                mirror_high=tuple(bool(m) for m in mirror_high), air_depth=depth)


def _bond_weights(node, face, periodic, mirror_low, mirror_high) -> np.ndarray:
    """(6, *shape) weight of the bond from each site along ``HALF_VECTORS``: ``face``
    (the share each end keeps times the face fraction, 1 on a staircase grid) where
    both ends are nodes, times the symmetry planes' share."""
    node_pad = sublattice.pad(node, periodic)
    out = np.zeros((6,) + node.shape)
    for k, v in enumerate(HALF_VECTORS):
        both = node & np.asarray(sublattice.read(node_pad, v))
        out[k] = np.where(both, face[k], 0.0) * _plane_share(node.shape, mirror_low,
                                                             mirror_high, v)
    return out


def _neighbours(idx, periodic, mirror_low, mirror_high):
    """(*shape, 12, 3) index of each site's neighbours along NEIGHBOUR_VECTORS,
    reflected through symmetry planes and wrapped, and (*shape, 12) whether it lies
    in the grid."""
    n = np.array(idx.shape[:-1])
    q = _reflect(idx[..., None, :] + NEIGHBOUR_VECTORS, n, periodic, mirror_low,
                 mirror_high)
    return q, np.all((q >= 0) & (q < n), axis=-1)


def _staircase_area(node, idx, origin, unit, air_fn, periodic, mirror_low,
                    mirror_high) -> np.ndarray:
    """Convective area per node (before the symmetry share) from the bonds missing
    towards the air (module docstring).

    A neighbour's index is reflected or wrapped axis by axis (``_reflect``), so
    each direction's neighbours are an outer product of three 1-D index maps (no
    (*shape, 12, 3) index table: the build of a 5 cm shaft spent most of its time
    there), and ``surface_area`` runs on the boundary nodes only."""
    shape = node.shape
    n = np.array(shape)
    missing = np.zeros(shape + (12,), bool)
    for k, v in enumerate(NEIGHBOUR_VECTORS):
        # per axis a: the reflected index of i + v_a (column a of a (n_a, 3) table)
        q = [_reflect(np.eye(3, dtype=np.int64)[a] * (np.arange(n[a]) + v[a])[:, None],
                      n, periodic, mirror_low, mirror_high)[:, a] for a in range(3)]
        ok = [(qa >= 0) & (qa < na) for qa, na in zip(q, n)]
        is_node = (node[np.ix_(*(np.clip(qa, 0, na - 1) for qa, na in zip(q, n)))]
                   & ok[0][:, None, None] & ok[1][None, :, None] & ok[2][None, None, :])
        outside = node & ~is_node
        if outside.any():
            at = np.nonzero(outside)
            hit = np.zeros(shape, bool)
            hit[outside] = air_fn(origin + unit * np.stack(
                [qa[i] for qa, i in zip(q, at)], -1))
            missing[..., k] = hit
    area = np.zeros(shape)
    rows = missing.any(-1)
    area[rows] = surface_area(missing[rows].astype(float), unit * SQRT2)
    return area


def _cut_grid(distance_fn, idx, origin, unit, periodic, mirror_low, mirror_high):
    """(node, weight, bond_weight, air_area, air_depth) of a cut-cell grid: the
    fractions of every cell near the surface (``_site_fractions``), small cells
    merged (``cut_cells.merge``), all times the symmetry planes' share."""
    shape = idx.shape[:-1]
    phi, volume, face, area = _site_fractions(distance_fn, idx, origin, unit,
                                              periodic, mirror_low, mirror_high)
    share = _plane_share(shape, mirror_low, mirror_high)
    cells = (volume > 0) | (area > 0)
    order = -np.ones(shape, np.int64)
    order[cells] = np.arange(int(cells.sum()))
    q, in_range = _neighbours(idx, periodic, mirror_low, mirror_high)
    qc = np.clip(q, 0, np.array(shape) - 1)
    neighbours = np.where(in_range, order[qc[..., 0], qc[..., 1], qc[..., 2]], -1)
    held, keep = cut_cells.merge(
        volume[cells], face[cells],
        np.stack([share[cells] * volume[cells], share[cells] * area[cells]], 1),
        neighbours[cells], unit * SQRT2)
    node = np.zeros(shape, bool)
    node[cells] = keep > 0
    if not node.any():
        raise InputError("the thermal domain holds no lattice node; refine spacing")
    weight, air_area, kept = (np.zeros(shape) for _ in range(3))
    weight[cells], air_area[cells], kept[cells] = held[:, 0], held[:, 1], keep
    weight, air_area = np.where(node, weight, 0.0), np.where(node, air_area, 0.0)
    # A bond keeps the face's fraction times the share each end keeps.
    kept_pad = np.asarray(sublattice.pad(kept, periodic))
    bond_face = np.stack([face[..., k] * kept * np.asarray(sublattice.read(kept_pad, v))
                          for k, v in enumerate(HALF_VECTORS)])
    bond_weight = _bond_weights(node, bond_face, periodic, mirror_low, mirror_high)
    depth = np.where(node & (air_area > 0), -phi, 0.0)
    return node, weight, bond_weight, air_area, depth


def _site_fractions(distance_fn, idx, origin, unit, periodic, mirror_low,
                    mirror_high):
    """(signed distance m, volume fraction, (*shape, 12) face fractions, surface
    area m^2) of every lattice site's cell (zero at the odd sites): sub-sampled
    for the cells within ``cut_cells.reach`` of the surface, whole inside it."""
    shape = idx.shape[:-1]
    pos = origin + unit * idx
    site = idx.sum(-1) % 2 == 0
    phi = np.full(shape, np.inf)
    phi[site] = cut_cells.distances(distance_fn, pos[site], "lattice sites")
    reach = cut_cells.reach(unit)  # cells beyond it meet neither body nor band
    _check_body_in_grid(distance_fn, shape, origin, unit, reach, periodic,
                        mirror_low, mirror_high)
    cut = site & (np.abs(phi) < reach)
    volume = np.where(site & (phi <= -reach), 1.0, 0.0)
    face = np.repeat(volume[..., None], 12, axis=-1)
    area = np.zeros(shape)
    if cut.any():
        frac = cut_cells.cut_fractions(distance_fn, pos[cut], unit)
        volume[cut], face[cut], area[cut] = frac.volume, frac.face, frac.area
    return phi, volume, face, area


def _check_body_in_grid(distance_fn, shape, origin, unit, reach, periodic,
                        mirror_low, mirror_high) -> None:
    """``InputError`` unless the cells of the sites one layer beyond each free side
    of the grid (not periodic, not a symmetry plane) lie clear of the body."""
    for a in range(3):
        for side, mirrored in ((-1, mirror_low[a]), (shape[a], mirror_high[a])):
            if periodic[a] or mirrored:
                continue
            layer = list(shape)
            layer[a] = 1
            idx = np.indices(layer).reshape(3, -1).T
            idx[:, a] = side
            idx = idx[idx.sum(1) % 2 == 0]
            phi = cut_cells.distances(distance_fn, origin + unit * idx, "grid sides")
            if len(phi) and phi.min() < reach:
                raise InputError(
                    f"the body reaches {reach - phi.min():.4g} m into the lattice "
                    f"layer beyond the grid's {'low' if side < 0 else 'high'} side "
                    f"along axis {a}; grow the grid (shape[{a}]={shape[a]}) or put "
                    "a symmetry plane there")
