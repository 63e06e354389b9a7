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
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dshaft.errors import InputError
from dshaft.lattice import HALF_VECTORS, NEIGHBOUR_VECTORS, SQRT2, sublattice

UNIT_VECTORS = NEIGHBOUR_VECTORS / SQRT2  # the 12 unit bond directions


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """A thermal domain on a dense FCC grid (numpy arrays, shape ``shape``).

    node: bool, lattice node inside the domain. weight: node share left by symmetry
    planes (1, 1/2, 1/4). bond_weight: (6, *shape) weight of the bond from each node
    along ``HALF_VECTORS[v]`` (0 = no bond, 1/2 in a symmetry plane). air_area:
    convective area per node, m^2 (already times ``weight``). fixed: bool, nodes held
    at a fixed temperature. spacing d (m), origin (3,) m, periodic (3 bools).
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


def build_grid(spacing, origin, shape, inside_fn, air_fn, fixed_fn=None,
               periodic=(False, False, False), mirror_low=(False, False, False),
               mirror_high=(False, False, False)) -> Grid:
    """A domain on the FCC grid.

    inside_fn(pos (M,3)) -> bool: the full (unreduced) domain. air_fn(pos) -> bool:
    points outside it that are air (convective surfaces). fixed_fn(idx (M,3) int,
    pos) -> bool: nodes held at the far-field temperature. mirror_low/high: a
    symmetry plane through the first/last layer of each axis.
    """
    shape = tuple(int(s) for s in shape)
    if min(shape) < 1:
        raise InputError(f"domain of {shape} lattice layers is empty; refine spacing")
    unit = spacing / SQRT2
    origin = np.asarray(origin, float)
    idx = np.indices(shape).transpose(1, 2, 3, 0)
    pos = origin + unit * idx
    node = (idx.sum(-1) % 2 == 0) & inside_fn(pos.reshape(-1, 3)).reshape(shape)
    if not node.any():
        raise InputError("the thermal domain holds no lattice node; refine spacing")

    weight = np.ones(shape)
    for a in range(3):
        for on, layer in ((mirror_low[a], 0), (mirror_high[a], shape[a] - 1)):
            if on:
                sl = [slice(None)] * 3
                sl[a] = layer
                weight[tuple(sl)] *= 0.5
    weight = np.where(node, weight, 0.0)

    bond_weight = np.zeros((6,) + shape)
    node_pad = sublattice.pad(node, periodic)
    for k, v in enumerate(HALF_VECTORS):
        w = (node & np.asarray(sublattice.read(node_pad, v))).astype(float)
        for a in range(3):
            if v[a] != 0:
                continue
            for on, layer in ((mirror_low[a], 0), (mirror_high[a], shape[a] - 1)):
                if on:
                    sl = [slice(None)] * 3
                    sl[a] = layer
                    w[tuple(sl)] *= 0.5
        bond_weight[k] = w

    missing = np.zeros(shape + (12,), bool)
    n = np.array(shape)
    for k, v in enumerate(NEIGHBOUR_VECTORS):
        q = _reflect(idx + v, n, periodic, mirror_low, mirror_high)
        in_range = np.all((q >= 0) & (q < n), axis=-1)
        qc = np.clip(q, 0, n - 1)
        is_node = in_range & node[qc[..., 0], qc[..., 1], qc[..., 2]]
        outside = node & ~is_node
        if outside.any():
            qpos = origin + unit * q[outside]
            hit = np.zeros(shape, bool)
            hit[outside] = air_fn(qpos)
            missing[..., k] = hit
    air_area = surface_area(missing.astype(float), spacing) * weight

    fixed = np.zeros(shape, bool)
    if fixed_fn is not None:
        fixed = node & fixed_fn(idx.reshape(-1, 3), pos.reshape(-1, 3)).reshape(shape)
    return Grid(node=node, weight=weight, bond_weight=bond_weight, air_area=air_area,
                fixed=fixed, spacing=float(spacing), origin=origin,
                periodic=tuple(bool(p) for p in periodic),
                mirror_low=tuple(bool(m) for m in mirror_low),
                mirror_high=tuple(bool(m) for m in mirror_high))


def nearest_nodes(grid: Grid, points, reflect, inside_fn, what="probe") -> np.ndarray:
    """Flat grid indices of the nodes nearest to ``points`` (M, 3).

    ``reflect(points)`` maps a point of the full domain into the modelled part
    (symmetry). A point outside ``inside_fn`` (the full domain) raises ``InputError``.
    """
    points = np.asarray(points, float).reshape(-1, 3)
    bad = ~inside_fn(points)
    if bad.any():
        p = points[np.argmax(bad)]
        raise InputError(
            f"{what} at ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m lies outside the domain")
    mapped = reflect(points)
    n = np.array(grid.shape)
    base = np.rint((mapped - grid.origin) / grid.unit).astype(np.int64)
    offsets = np.indices((3, 3, 3)).reshape(3, -1).T - 1
    cand = base[:, None, :] + offsets[None]
    ok = np.all((cand >= 0) & (cand < n), axis=-1)
    cc = np.clip(cand, 0, n - 1)
    ok &= grid.node[cc[..., 0], cc[..., 1], cc[..., 2]]
    delta = (grid.origin + grid.unit * cand) - mapped[:, None, :]
    # Ties (equidistant nodes) go to the node in the probe's own z layer.
    d2 = (delta**2).sum(-1) + 1e-6 * delta[..., 2] ** 2
    d2 = np.where(ok, d2, np.inf)
    best = np.argmin(d2, axis=1)
    dist = np.sqrt(((delta**2).sum(-1))[np.arange(len(points)), best])
    if not np.all(dist <= grid.spacing):
        p = points[np.argmax(~(dist <= grid.spacing))]
        raise InputError(f"{what} at ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m has no "
                         f"lattice node within {grid.spacing:.4g} m")
    chosen = cc[np.arange(len(points)), best]
    return np.ravel_multi_index(tuple(chosen.T), grid.shape)
