"""Face-centred cubic (FCC) lattices: nodes, the 12-neighbour bond table, subsets.

Every scene in dshaft lives on one FCC lattice (PHYSICS.md section 1; the seed's
"tetrahedral packing, each node connected to twelve neighbours"). Nodes are kept as
integer coordinates in units of half the cubic cell, ``a/2 = d/sqrt(2)``, so that
neighbour search is exact integer arithmetic, and bonds carry their reference vector
explicitly, which makes periodic boundaries free for the bonded mechanics and the
thermal network alike.

Orientation ``"100"`` puts the cubic axes along x, y, z. Orientation ``"111"`` puts the
cube diagonal [111] along z, with x along [1-10] and y along [11-2].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dshaft import memory
from dshaft.errors import InputError

SQRT2 = np.sqrt(2.0)

# The 12 nearest-neighbour vectors of FCC in half-cell integer units; the first six
# are one of each +/- pair, which is enough to list every bond once.
HALF_VECTORS = np.array(
    [[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]],
    dtype=np.int64,
)
NEIGHBOUR_VECTORS = np.concatenate([HALF_VECTORS, -HALF_VECTORS])

ROTATIONS = {
    "100": np.eye(3),
    "111": np.array(
        [
            [1.0 / SQRT2, -1.0 / SQRT2, 0.0],
            [1.0 / np.sqrt(6.0), 1.0 / np.sqrt(6.0), -2.0 / np.sqrt(6.0)],
            [1.0 / np.sqrt(3.0), 1.0 / np.sqrt(3.0), 1.0 / np.sqrt(3.0)],
        ]
    ),
    # [110] along z, x along [001], y along [1-10] (used by calibration for the
    # [110] wave speed).
    "110": np.array(
        [
            [0.0, 0.0, 1.0],
            [1.0 / SQRT2, -1.0 / SQRT2, 0.0],
            [1.0 / SQRT2, 1.0 / SQRT2, 0.0],
        ]
    ),
}

# Periodic translation of one "cell" along each rotated axis, in half-cell integers,
# and how many nodes one cell holds.
_CELL_VECTORS = {
    "100": np.array([[2, 0, 0], [0, 2, 0], [0, 0, 2]], dtype=np.int64),
    "111": np.array([[1, -1, 0], [1, 1, -2], [2, 2, 2]], dtype=np.int64),
    "110": np.array([[0, 0, 2], [1, -1, 0], [1, 1, 0]], dtype=np.int64),
}
# For "111" the z "cell" is one close-packed layer (a third of the [222] period).
_CELL_LAYERS = {"100": 1, "111": 3, "110": 1}


@dataclasses.dataclass(frozen=True, eq=False)
class Lattice:
    """Nodes and bonds of an FCC lattice.

    Attributes:
      position: (N, 3) float64 reference positions, metres.
      bond_i, bond_j: (B,) int node indices of each bond, every bond listed once.
      bond_vector: (B, 3) float64 reference vector from node i to node j (periodic
        images resolved), metres; its length is ``spacing``.
      spacing: neighbour distance d (= particle diameter), metres.
      orientation: "100" or "111".
      box: (3,) float64 lengths of the generating box, metres.
      periodic: three bools, the axes that wrap.
    """

    position: np.ndarray
    bond_i: np.ndarray
    bond_j: np.ndarray
    bond_vector: np.ndarray
    spacing: float
    orientation: str
    box: np.ndarray
    periodic: tuple[bool, bool, bool]

    @property
    def n_nodes(self) -> int:
        return int(self.position.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bond_i.shape[0])

    @property
    def node_volume(self) -> float:
        """Volume per node, d^3/sqrt(2) (PHYSICS.md section 1)."""
        return float(self.spacing**3 / SQRT2)

    def coordination(self) -> np.ndarray:
        """Number of bonds at each node, (N,) int."""
        return np.bincount(
            np.concatenate([self.bond_i, self.bond_j]), minlength=self.n_nodes
        )

    def subset(self, keep: np.ndarray) -> "Lattice":
        """The lattice restricted to nodes where ``keep`` is true, bonds re-indexed."""
        keep = np.asarray(keep, bool)
        new_index = np.full(self.n_nodes, -1, np.int64)
        new_index[keep] = np.arange(int(keep.sum()))
        both = keep[self.bond_i] & keep[self.bond_j]
        return dataclasses.replace(
            self,
            position=self.position[keep],
            bond_i=new_index[self.bond_i[both]],
            bond_j=new_index[self.bond_j[both]],
            bond_vector=self.bond_vector[both],
        )

    def translated(self, offset) -> "Lattice":
        return dataclasses.replace(self, position=self.position + np.asarray(offset))


def _check_orientation(orientation: str) -> None:
    if orientation not in ROTATIONS:
        raise InputError(
            f"orientation={orientation!r} is not supported; use '100', '110' or '111'"
        )


def fcc_box(
    cells: tuple[int, int, int],
    spacing: float,
    orientation: str = "100",
    periodic: tuple[bool, bool, bool] = (False, False, False),
) -> Lattice:
    """An FCC block of ``cells`` repeat units, its low corner at the origin.

    For "100" a cell is the cubic cell (4 nodes, edge sqrt(2) d). For "111" a cell is
    d along x, sqrt(3) d along y and one close-packed layer (sqrt(2/3) d) along z,
    with 2 nodes per cell and layer; z can be periodic only when nz is a multiple
    of 3 (ABC stacking).
    """
    _check_orientation(orientation)
    cells = tuple(int(c) for c in cells)
    if len(cells) != 3 or min(cells) < 1:
        raise InputError(f"cells={cells} must be three positive integers")
    if not spacing > 0:
        raise InputError(f"spacing={spacing} must be > 0 (metres)")
    if orientation == "111" and periodic[2] and cells[2] % 3:
        raise InputError(
            f"cells[2]={cells[2]}: a [111] stack is periodic along z only for a "
            "multiple of 3 layers"
        )
    rot = ROTATIONS[orientation]
    unit = spacing / SQRT2
    cell_len = np.linalg.norm(_CELL_VECTORS[orientation], axis=1) * unit
    cell_len[2] /= _CELL_LAYERS[orientation]
    box = cell_len * np.array(cells)

    # Candidate integer points covering the rotated box, then keep those inside.
    corners = np.array(
        [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float
    ) * box
    cubic = corners @ rot / unit  # rotated -> cubic frame, in half-cell units
    lo = np.floor(cubic.min(0)) - 1
    hi = np.ceil(cubic.max(0)) + 1
    _check_memory(cells, orientation, np.prod(hi - lo + 1))
    axes = [np.arange(lo[k], hi[k] + 1, dtype=np.int64) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    grid = grid[grid.sum(1) % 2 == 0]
    rotated = (grid * unit) @ rot.T
    eps = 1e-6 * spacing
    inside = np.all((rotated > -eps) & (rotated < box - eps), axis=1)
    points = grid[inside]
    position = rotated[inside]
    position[np.abs(position) < eps] = 0.0
    bond_i, bond_j, bond_vec = _bonds(points, rot, unit, box, periodic)
    return Lattice(
        position=position,
        bond_i=bond_i,
        bond_j=bond_j,
        bond_vector=bond_vec,
        spacing=float(spacing),
        orientation=orientation,
        box=box,
        periodic=tuple(bool(p) for p in periodic),
    )


def nodes_per_cell(orientation: str) -> int:
    """Nodes in one generating cell of ``fcc_box``: 4 for "100", 2 otherwise (FCC
    has one node per two half-cell units of volume)."""
    volume = abs(np.linalg.det(_CELL_VECTORS[orientation]))
    return round(volume / 2 / _CELL_LAYERS[orientation])


def _check_memory(cells, orientation, n_candidates) -> None:
    """Refuse a block whose layout cannot fit in host memory (``dshaft.memory``)
    before its candidate grid is allocated."""
    n_nodes = nodes_per_cell(orientation) * float(np.prod(np.array(cells, float)))
    # (every node bonds to at most 6 neighbours listed once)
    need = memory.lattice_bytes(float(n_candidates), n_nodes, 6 * n_nodes)
    memory.require(
        f"an FCC block of {'x'.join(str(c) for c in cells)} cells ({n_nodes:.3g} nodes)",
        need, memory.host_available(), "host memory to lay out",
        "use a coarser spacing or a smaller block")


def _bonds(points, rot, unit, box, periodic):
    """Bond table by exact integer look-up of each node's six half-neighbours."""
    # Periodic images are found by wrapping the rotated coordinates into the box.
    base = points.min(0)
    span = points.max(0) - base + 3
    mult = np.array([span[1] * span[2], span[2], 1], dtype=np.int64)

    def key(p):
        return ((p - base + 1) * mult).sum(-1)

    keys = key(points)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    bond_i, bond_j, bond_vec = [], [], []
    for v in HALF_VECTORS:
        q = points + v
        qpos = (q * unit) @ rot.T
        for k in range(3):
            if periodic[k]:
                shift = np.floor(qpos[:, k] / box[k] + 1e-9)
                qpos[:, k] -= shift * box[k]
        # Back to integers after wrapping (exact for commensurate boxes).
        q = np.rint(qpos @ rot / unit).astype(np.int64)
        kq = key(q)
        pos = np.clip(np.searchsorted(sorted_keys, kq), 0, len(keys) - 1)
        found = (sorted_keys[pos] == kq) & np.all(q - base >= -1, axis=1) & np.all(
            q - base + 1 < span, axis=1
        )
        bond_i.append(np.nonzero(found)[0])
        bond_j.append(order[pos[found]])
        bond_vec.append(np.broadcast_to((v * unit) @ rot.T, (int(found.sum()), 3)))
    return (
        np.concatenate(bond_i).astype(np.int64),
        np.concatenate(bond_j).astype(np.int64),
        np.concatenate(bond_vec).astype(np.float64),
    )


def chain(n: int, spacing: float) -> Lattice:
    """A straight line of ``n`` nodes along z from the origin, bonded to neighbours."""
    memory.require(f"a chain of {n} nodes", memory.lattice_bytes(0, n, n),
                   memory.host_available(), "host memory to lay out",
                   "use fewer nodes")
    position = np.zeros((n, 3))
    position[:, 2] = spacing * np.arange(n)
    idx = np.arange(n - 1, dtype=np.int64)
    vec = np.zeros((n - 1, 3))
    vec[:, 2] = spacing
    return Lattice(
        position=position,
        bond_i=idx,
        bond_j=idx + 1,
        bond_vector=vec,
        spacing=float(spacing),
        orientation="100",
        box=np.array([spacing, spacing, n * spacing]),
        periodic=(False, False, False),
    )
