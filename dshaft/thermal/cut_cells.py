"""Cut cells: the thermal network's boundary nodes following a curved body surface.

The FCC network is a finite-volume scheme on the Voronoi cells of the lattice
(rhombic dodecahedra of volume ``V = d^3/sqrt 2``, 12 rhombic faces of area
``A_f = d^2/(2 sqrt 2)`` at distance d/2 from the node): the bond conductance
``G = k d/(2 sqrt 2)`` is ``k A_f / d``. A body ``{distance_fn < 0}`` whose surface
falls between the nodes cuts some cells; each cut cell is given (PHYSICS.md
section 3, the cut-cell form of the network)

- the capacity of the part of its cell inside the body: ``rho c V f``;
- bond conductances through the parts of the shared faces inside the body:
  ``k A_f g / d`` (face fraction g);
- convection through the area ``A_s`` of the body surface inside its cell, in series
  with conduction from the node to the surface (depth ``delta``, m, along the
  normal): ``h A_s / (1 + h delta / k)`` (``conduction.surface_conductance``).

The fractions are computed once on the host by sub-sampling each cut cell and its
faces (``CUT_SAMPLES`` per cubic-cell edge) with a linear ramp of width one
sub-sample across the surface, so that they are continuous (piecewise linear) in
the body's shape; the surface area is the integral of a smoothed delta function of
the signed distance (raised cosine of half-width ``AREA_WIDTH`` sub-samples), exact
for planes and cylinders up to the quadrature.

Small cells (volume fraction below ``MERGE_FULL``) would collapse the explicit
step's limit ``C_i / (sum G + h A)``; they hand their volume and surface area, in a
share that rises smoothly from all (fraction <= ``MERGE_NONE``) to none (fraction
>= ``MERGE_FULL``), to neighbours with larger fractions (in proportion to the shared
face and the difference of fractions), and their bonds are scaled by the share they
keep. Every coefficient of the network is then continuous in the body's shape;
no node's own cell is smaller than ``MERGE_NONE`` of a cell, and a node keeps the
same share of its capacity and of its bonds, so the stability limit stays within a
small factor of the bulk one (0.5-0.8 of it on the cylinders of the tests).
Symmetry planes keep working: the fractions are those of the whole (mirrored) body,
times the plane factors of ``geometry``.

Reference: the cut-cell (embedded-boundary) finite-volume method, e.g. Ye, Mittal,
Udaykumar & Shyy (1999) J. Comput. Phys. 156:209 (cell merging for small cells).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from dshaft.errors import InputError
from dshaft.lattice import NEIGHBOUR_VECTORS

# Sub-samples per cubic-cell edge (odd, so that no sub-sample lies on a cell face):
# volume and face fractions to ~1e-3 of a cell at worst (a face parallel to the
# sub-sample layers), the total volume of a cylinder to ~1e-4.
CUT_SAMPLES = 15
# Half-width of the smoothed surface delta, in sub-samples (3: the total area of a
# cylinder to ~3e-4; wider smears each cell's area further into its neighbours).
AREA_WIDTH = 3.0
# Volume fractions between which a small cell hands on its volume and area.
MERGE_NONE = 0.15
MERGE_FULL = 0.4
# Added to the face fractions that weight the hand-on (``merge``).
_FACE_FLOOR = 1e-3
# Sites per chunk of the sub-sampling (memory ~ chunk * samples * 24 bytes).
_CHUNK = 2048


class CutCells(NamedTuple):
    """Fractions of lattice cells against a body, per site (arrays of ``(M,)``).

    volume: fraction of the cell inside the body. face: (M, 12) fraction inside of
    the face shared with the neighbour along ``NEIGHBOUR_VECTORS[b]``. area: body
    surface inside the cell, m^2.
    """

    volume: np.ndarray
    face: np.ndarray
    area: np.ndarray


@functools.lru_cache(maxsize=8)
def _cell_samples(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) sub-sample offsets, in half-cell units, of the Voronoi cell of a node
    and (S,) their weights: the centres of a ``samples``^3 grid of sub-cubes over
    [-1, 1]^3 that meet the rhombic dodecahedron |x_a| + |x_b| <= 1, each weighted
    by the share of the sub-cube inside it (from 7^3 points per sub-cube), so that
    the weights sum to the cell's volume (to ~1e-5) and the cells tile space."""
    step = 2.0 / samples
    c = (np.arange(samples) + 0.5) * step - 1.0
    p = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
    fine = ((np.arange(7) + 0.5) / 7 - 0.5) * step  # odd: no point on a face
    sub = np.stack(np.meshgrid(fine, fine, fine, indexing="ij"), -1).reshape(-1, 3)
    a = np.abs(p)
    # only sub-cubes within a half-diagonal of the boundary need the fine count
    margin = (a[:, 0] + a[:, 1] < 1 + step) & (a[:, 0] + a[:, 2] < 1 + step) & (
        a[:, 1] + a[:, 2] < 1 + step)
    p = p[margin]
    q = np.abs(p[:, None, :] + sub)
    inside = (q[..., 0] + q[..., 1] < 1) & (q[..., 0] + q[..., 2] < 1) & (
        q[..., 1] + q[..., 2] < 1)
    weight = inside.mean(1)
    keep = weight > 0
    return p[keep], weight[keep]


@functools.lru_cache(maxsize=8)
def _face_samples(samples: int) -> np.ndarray:
    """(12, S_f, 3) sub-sample offsets, half-cell units, of the face shared with
    the neighbour along each ``NEIGHBOUR_VECTORS[b]``: the rhombus with vertices at
    the two cube axes of the bond (diagonal of length 2 along ``e_a s_a - e_b s_b``)
    and at +-1/2 along the third axis, centred at h/2."""
    c = (np.arange(samples) + 0.5) * (2.0 / samples) - 1.0
    al, be = (x.reshape(-1) for x in np.meshgrid(c, c, indexing="ij"))
    keep = np.abs(al) + np.abs(be) < 1
    al, be = al[keep, None], be[keep, None]
    out = []
    for h in NEIGHBOUR_VECTORS:
        a, b = np.flatnonzero(h)
        along = np.zeros(3)
        along[a], along[b] = h[a], -h[b]
        third = np.zeros(3)
        third[3 - a - b] = 1.0
        out.append(h / 2.0 + 0.5 * (al * along + be * third))
    return np.stack(out)


def reach(unit: float, samples: int = CUT_SAMPLES) -> float:
    """Distance from a node, m, beyond which the surface (and the band of its
    smoothed delta) misses the node's cell: the cell's circumradius ``unit`` plus
    the band's half-width."""
    return unit * (1.0 + AREA_WIDTH * 2.0 / samples)


def distances(distance_fn, points, what: str) -> np.ndarray:
    """``distance_fn`` at ``points`` (..., 3), checked: one finite value per point
    (``InputError`` naming ``what`` otherwise)."""
    phi = np.asarray(distance_fn(points.reshape(-1, 3)), float)
    if phi.shape != (points.size // 3,) or not np.all(np.isfinite(phi)):
        raise InputError(f"distance_fn must return one finite signed distance (m) "
                         f"per point for the {what}, got shape {phi.shape}")
    return phi.reshape(points.shape[:-1])


def cut_fractions(distance_fn, points, unit: float,
                  samples: int = CUT_SAMPLES) -> CutCells:
    """The ``CutCells`` of the lattice cells centred at ``points`` (M, 3), m, on a
    lattice of half-cell ``unit`` (m), against the body ``{distance_fn < 0}``.

    ``distance_fn(p (K, 3)) -> (K,)``: signed distance to the body surface, m,
    negative inside (an exact distance, or one that is exact to within a small
    fraction of ``unit`` near the surface). Each sub-sample counts
    ``clip(1/2 - phi/s, 0, 1)`` (s: its spacing), so the fractions are continuous
    in the shape; the area sums ``(1 + cos(pi phi/w))/(2 w)`` over |phi| < w,
    ``w = AREA_WIDTH s``, times the sub-sample's volume.
    """
    points = np.asarray(points, float).reshape(-1, 3)
    cell, weight = _cell_samples(samples)
    cell = cell * unit
    weight = weight / weight.sum()  # of the cell's volume d^3/sqrt2 = 2 u^3
    face = _face_samples(samples) * unit
    step = 2.0 * unit / samples
    width = AREA_WIDTH * step
    volume = np.empty(len(points))
    area = np.empty(len(points))
    faces = np.empty((len(points), len(NEIGHBOUR_VECTORS)))
    for lo in range(0, len(points), _CHUNK):
        p = points[lo:lo + _CHUNK]
        phi = distances(distance_fn, p[:, None, :] + cell, "cell sub-samples")
        volume[lo:lo + len(p)] = np.clip(0.5 - phi / step, 0.0, 1.0) @ weight
        bump = np.where(np.abs(phi) < width,
                        (1.0 + np.cos(np.pi * phi / width)) / (2.0 * width), 0.0)
        area[lo:lo + len(p)] = bump @ weight * (2.0 * unit**3)
        phi_f = distances(distance_fn, p[:, None, None, :] + face, "face sub-samples")
        faces[lo:lo + len(p)] = np.clip(0.5 - phi_f / step, 0.0, 1.0).mean(2)
    return CutCells(volume, faces, area)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def keep_share(volume) -> np.ndarray:
    """Share of its own volume, area and bonds a cell keeps, from its volume
    fraction: 0 up to ``MERGE_NONE``, 1 from ``MERGE_FULL``, smoothstep between."""
    return _smoothstep((np.asarray(volume) - MERGE_NONE) / (MERGE_FULL - MERGE_NONE))


def merge(volume, face, amounts, neighbours, spacing):
    """Hand the volume and area of small cells on to their neighbours.

    volume: (M,) volume fractions; face: (M, 12) fractions of the faces to the
    ``NEIGHBOUR_VECTORS`` neighbours; amounts: (M, n) what is handed on (columns:
    the reduced volume and area shares); neighbours: (M, 12) index of each
    neighbour among the M cells, -1 where it is none of them. Cells are visited in
    increasing volume fraction; each keeps ``keep_share`` of what it holds (its own
    plus what it received) and hands the rest to the neighbours with a larger
    fraction, weighted by ``(g + _FACE_FLOOR) (f_j - f_i)``. Returns (kept amounts
    (M, n), keep share (M,)); a cell that has no larger neighbour keeps everything
    (share 1), and raises ``InputError`` when it is smaller than ``MERGE_NONE``.
    """
    held = np.array(amounts, float)
    share = keep_share(volume)
    valid = neighbours >= 0
    f_nb = np.where(valid, volume[np.where(valid, neighbours, 0)], -np.inf)
    # The floor on g lets a cell with no face inside (the area's band only) hand
    # its area on by fractions alone; both factors are continuous in the shape.
    weights = np.where(valid, (face + _FACE_FLOOR)
                       * np.maximum(f_nb - volume[:, None], 0.0), 0.0)
    small = np.flatnonzero(share < 1.0)
    for i in small[np.argsort(volume[small], kind="stable")]:
        if not held[i].any():
            continue
        total = weights[i].sum()
        if total <= 0.0:
            if volume[i] <= MERGE_NONE:
                raise InputError(
                    f"a cut cell holds {volume[i]:.3g} of a lattice cell and has no "
                    f"larger neighbour: the body is thinner than the lattice; refine "
                    f"spacing={spacing:.4g} m")
            share[i] = 1.0
            continue
        given = (1.0 - share[i]) * held[i]
        held[i] -= given
        np.add.at(held, neighbours[i][weights[i] > 0],
                  np.outer(weights[i][weights[i] > 0] / total, given))
    return held, share


