"""Probes that interpolate: a thermal field read at true positions between the nodes.

The FCC nodes are the even sites (i + j + k even) of the dense grid of spacing
u = d/sqrt 2 (``geometry``). Every site is given a value (``fill_rules``): a node its
own; an odd site (a hole) the mean of its six axial neighbours, all nodes; a site
whose neighbours are not all there (at the grid's faces, or outside a body's
curved surface) the minimum-norm affine combination of the nodes around it that
reproduces linear fields, over its nearest ring of nodes where that allows one,
else over the next rings too (``_rings``: out to 3 u; linear extrapolation from
inside a body). The field is then trilinear on the dense grid. So the
interpolation is exact for linear fields and second order (error O(u^2)) for
smooth ones; it is continuous in the point, linear in the field.

Points are mapped into the modelled part first (``reflect``: mirrored through
symmetry planes, wrapped on periodic axes), and a site's neighbours across a plane
or a periodic face are the mirrored or wrapped ones (``geometry._reflect``).

- ``stencil(config, points)``: on the host, the static stencil of each point
  (sites and weights), what ``dshaft.run`` records with;
- ``sample(config, field, points)``: the same interpolation in jax.numpy, for
  points that may be traced: differentiable in the field and in the points
  (``dshaft.thermal.sample``).

The two agree to round-off (same rules, same cell and weights).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import InputError
from dshaft.thermal.geometry import _reflect

_AXIAL = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1),
                   (0, 0, -1)])
_CORNERS = np.array(list(np.ndindex(2, 2, 2)))  # the trilinear cell's 8 corners
MAX_RING2 = 9  # the farthest ring of neighbours a rule may use: |offset|^2 <= 9 u^2


def _rings(parity: int) -> list[np.ndarray]:
    """The growing sets of node offsets around a site of ``parity`` (1: a hole,
    whose neighbours at odd offsets are nodes; 0: an even site off the domain):
    all offsets out to each distance in turn, nearest first (a hole: the 6 axial
    sites, then the 8 (+-1, +-1, +-1), then the 24 (+-2, +-1, 0), ...)."""
    q = np.array(list(np.ndindex(7, 7, 7))) - 3
    q = q[(q.sum(1) % 2 == parity) & (np.abs(q).sum(1) > 0)]
    d2 = (q * q).sum(1)
    q = q[np.argsort(d2, kind="stable")]
    d2 = np.sort(d2)
    return [q[d2 <= r] for r in np.unique(d2) if r <= MAX_RING2]


_RINGS = {1: _rings(1), 0: _rings(0)}
EPS = 1e-9  # tolerance of a rule's reproduction of linear fields


class FillRules(NamedTuple):
    """How each grid site gets a value (module docstring). ``node``: the nodes.
    ``interior``: holes with all six axial neighbours in the grid (their mean).
    ``site`` (E,), ``neighbour`` (E, J), ``weight`` (E, J): the other sites with a
    rule (flat indices; weight 0 pads). ``valid``: sites with a value."""

    node: np.ndarray
    interior: np.ndarray
    site: np.ndarray
    neighbour: np.ndarray
    weight: np.ndarray
    valid: np.ndarray


class Stencil(NamedTuple):
    """Static probe stencils: ``sites`` (U,) ascending flat grid indices the probes
    read; ``index`` (M, K) into ``sites`` and ``weight`` (M, K) per probe (0 pads);
    ``points`` (M, 3) m, as given."""

    sites: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    points: np.ndarray

    def apply(self, values):
        """(..., M) probe values from (..., U) values at ``sites`` (jax.numpy,
        differentiable)."""
        values = jnp.asarray(values)
        w = jnp.asarray(self.weight, values.dtype)
        return jnp.sum(values[..., self.index] * w, axis=-1)


def reflect(grid, points, xp=np):
    """(M, 3) points of the whole body mapped into the modelled part: mirrored
    through the grid's symmetry planes, wrapped on its periodic axes."""
    cols = []
    for a in range(3):
        x = points[:, a]
        o, n = grid.origin[a], grid.shape[a]
        if grid.periodic[a]:
            x = o + xp.mod(x - o, n * grid.unit)
        else:
            if grid.mirror_low[a]:
                x = o + xp.abs(x - o)
            if grid.mirror_high[a]:
                top = o + (n - 1) * grid.unit
                x = top - xp.abs(top - x)
        cols.append(x)
    return xp.stack(cols, axis=1)


def domain_inside(config):
    """inside_fn(points (M, 3)) -> bool: points of the whole body of a scene."""
    geo = config.dim("geometry")
    eps = 1e-9 * config.grid.spacing
    if geo == "slab":
        th = config.dim("thickness")
        return lambda p: (p[:, 2] >= -eps) & (p[:, 2] <= th + eps)
    if geo == "cylinder":
        r, length = config.dim("radius"), config.dim("length")
        return lambda p: ((np.hypot(p[:, 0], p[:, 1]) <= r + eps) & (p[:, 2] >= -eps)
                          & (p[:, 2] <= length + eps))
    if geo == "shaft":
        hw, bottom = config.dim("half_width"), config.dim("bottom")
        return lambda p: ((np.abs(p[:, 0]) <= hw + eps) & (np.abs(p[:, 1]) <= hw + eps)
                          & (p[:, 2] >= bottom - eps) & (p[:, 2] <= eps))
    return lambda p: np.ones(len(p), bool)


def _check_points(points, what="probes") -> np.ndarray:
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{what} must be a list of (x, y, z) points, got shape "
                         f"{points.shape}")
    if not np.all(np.isfinite(points)):
        raise InputError(f"{what} must be finite (x, y, z) points in metres")
    return points


def check_inside(config, points, what="probe") -> None:
    """Raise ``InputError`` for the first point outside the scene's whole body."""
    bad = ~domain_inside(config)(points)
    if bad.any():
        p = points[np.argmax(bad)]
        raise InputError(f"{what} at ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m lies "
                         "outside the domain")


@functools.lru_cache(maxsize=16)
def fill_rules(config) -> FillRules:
    """The ``FillRules`` of a scene's grid (cached per config)."""
    g = config.grid
    shape = np.array(g.shape)
    node = g.node
    idx = np.indices(g.shape).transpose(1, 2, 3, 0)
    odd = idx.sum(-1) % 2 == 1
    interior = odd.copy()
    for v in _AXIAL:
        q = idx + v
        ok = np.all((q >= 0) & (q < shape), axis=-1)
        qc = np.clip(q, 0, shape - 1)
        interior &= ok & node[qc[..., 0], qc[..., 1], qc[..., 2]]
    sites, neighbours, weights = [], [], []
    valid = node | interior
    for parity in (1, 0):
        todo = ~valid & ((idx.sum(-1) % 2) == parity)
        for ring in _RINGS[parity]:
            if not todo.any():
                break
            where = np.argwhere(todo)
            nbr, w, ok = _affine_rule(g, where, ring)
            hit = where[ok]
            sites.append(np.ravel_multi_index(tuple(hit.T), g.shape))
            neighbours.append(nbr[ok])
            weights.append(w[ok])
            todo[tuple(hit.T)] = False
            valid[tuple(hit.T)] = True
    width = max([n.shape[1] for n in neighbours], default=1)
    pad = [(np.pad(n, ((0, 0), (0, width - n.shape[1]))),
            np.pad(w, ((0, 0), (0, width - w.shape[1])))) for n, w in
           zip(neighbours, weights)]
    return FillRules(
        node=node, interior=interior,
        site=np.concatenate(sites or [np.zeros(0, np.int64)]).astype(np.int64),
        neighbour=np.concatenate([p[0] for p in pad] or [np.zeros((0, 1), np.int64)]),
        weight=np.concatenate([p[1] for p in pad] or [np.zeros((0, 1))]),
        valid=valid)


def _affine_rule(grid, where, ring):
    """(neighbours (E, J) flat, weights (E, J), ok (E,)): the minimum-norm weights
    on the nodes among ``where + ring`` (mirrored/wrapped) that reproduce every
    linear field at ``where``; ok False where no such weights exist."""
    shape = np.array(grid.shape)
    q = where[:, None, :] + ring[None]
    q = _reflect(q, shape, grid.periodic, grid.mirror_low, grid.mirror_high)
    ok = np.all((q >= 0) & (q < shape), axis=-1)
    qc = np.clip(q, 0, shape - 1)
    avail = ok & grid.node[qc[..., 0], qc[..., 1], qc[..., 2]]
    # Rows [1, dx, dy, dz] of the available neighbours (the unreflected offsets: a
    # mirrored node stands for its image, which carries the same value).
    rows = np.concatenate([np.ones(ring.shape[:1] + (1,)), ring], 1)
    a = avail[..., None] * rows[None]  # (E, J, 4)
    gram = np.einsum("ejk,ejl->ekl", a, a)
    e0 = np.zeros(4)
    e0[0] = 1.0
    coef = np.einsum("ekl,l->ek", np.linalg.pinv(gram, hermitian=True), e0)
    w = np.einsum("ejk,ek->ej", a, coef)
    residual = np.abs(np.einsum("ejk,ej->ek", a, w) - e0).max(-1)
    flat = np.ravel_multi_index(tuple(np.moveaxis(qc, -1, 0)), grid.shape)
    return flat, np.where(avail, w, 0.0), residual < EPS


def _cell(grid, points, xp):
    """(corner flat indices (M, 8), trilinear weights (M, 8)) of the dense-grid
    cell holding each (reflected) point; clamped cells at the grid's faces."""
    s = (points - xp.asarray(grid.origin, points.dtype)) / grid.unit
    lows, fracs, highs = [], [], []
    for a in range(3):
        n = grid.shape[a]
        if grid.periodic[a]:
            b = xp.floor(s[:, a])
            f = s[:, a] - b
            b = xp.mod(b, n).astype(np.int32)
            hi = xp.mod(b + 1, n)
        else:
            b = xp.clip(xp.floor(s[:, a]), 0, max(n - 2, 0))
            f = s[:, a] - b
            b = b.astype(np.int32)
            hi = xp.minimum(b + 1, n - 1)
        lows.append(b)
        highs.append(hi)
        fracs.append(f)
    idx, wts = [], []
    for corner in _CORNERS:
        ijk = [highs[a] if corner[a] else lows[a] for a in range(3)]
        w = 1.0
        for a in range(3):
            w = w * (fracs[a] if corner[a] else 1.0 - fracs[a])
        idx.append((ijk[0] * grid.shape[1] + ijk[1]) * grid.shape[2] + ijk[2])
        wts.append(w)
    return xp.stack(idx, axis=1), xp.stack(wts, axis=1)


def stencil(config, points, what="probe") -> Stencil:
    """The static ``Stencil`` of ``points`` (M, 3) m of the whole body (host).

    A point outside the body, or one whose cell holds a site with no value (no
    node near it), raises ``InputError``."""
    points = _check_points(points, what + "s")
    check_inside(config, points, what)
    grid = config.grid
    rules = fill_rules(config)
    corner, cw = _cell(grid, reflect(grid, points), np)
    rule_of = {int(s): k for k, s in enumerate(rules.site)}
    flat_node = rules.node.reshape(-1)
    flat_interior = rules.interior.reshape(-1)
    nz = grid.shape[2]
    ny = grid.shape[1]
    strides = np.array([ny * nz, nz, 1])
    per_point = []
    for m in range(len(points)):
        acc: dict[int, float] = {}
        for c, w in zip(corner[m], cw[m]):
            if w == 0.0:
                continue
            c = int(c)
            if flat_node[c]:
                terms = [(c, 1.0)]
            elif flat_interior[c]:
                terms = [(c + int(v @ strides), 1.0 / 6.0) for v in _AXIAL]
            elif c in rule_of:
                k = rule_of[c]
                terms = [(int(n), float(x)) for n, x in
                         zip(rules.neighbour[k], rules.weight[k]) if x != 0.0]
            else:
                p = points[m]
                raise InputError(f"{what} at ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m "
                                 "has no lattice node near it to interpolate from")
            for site, x in terms:
                acc[site] = acc.get(site, 0.0) + w * x
        per_point.append(acc)
    sites = np.array(sorted({s for acc in per_point for s in acc}), np.int64)
    width = max(len(acc) for acc in per_point)
    index = np.zeros((len(points), width), np.int64)
    weight = np.zeros((len(points), width))
    for m, acc in enumerate(per_point):
        keys = np.fromiter(acc, np.int64, len(acc))
        index[m, :len(acc)] = np.searchsorted(sites, keys)
        weight[m, :len(acc)] = [acc[int(k)] for k in keys]
    return Stencil(sites, index, weight, points)


def sample(config, field, points):
    """(M,) the field interpolated at ``points`` (M, 3) m of the whole body.

    field: the grid's shape (e.g. ``state.temperature``) or flat over its sites;
    only node values are read. points: may be traced (jax.grad through the cage
    offset): the value is differentiable in ``field`` and in ``points`` (piecewise
    trilinear: continuous, with the gradient of the cell holding the point). The
    same interpolation as ``stencil`` (module docstring). Concrete points outside
    the body raise ``InputError``; traced ones get NaN where no node is near.
    """
    g = config.grid
    if not isinstance(points, jax.core.Tracer):
        check_inside(config, _check_points(points), "sample point")
    field = jnp.reshape(jnp.asarray(field), g.shape)
    points = jnp.asarray(points, field.dtype)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points must be (M, 3), got shape {points.shape}")
    rules = fill_rules(config)
    filled = _filled(rules, field)
    corner, cw = _cell(g, reflect(g, points, jnp), jnp)
    value = jnp.sum(filled[corner] * cw, axis=1)
    missing = jnp.any((cw != 0) & ~jnp.asarray(rules.valid.reshape(-1))[corner],
                      axis=1)
    return jnp.where(missing, jnp.nan, value)


def _filled(rules: FillRules, field):
    """(N,) flat values of every site (``FillRules``), 0 where none."""
    padded = jnp.pad(field, 1)
    n = field.shape
    mean = sum(jax.lax.slice(padded, tuple(1 + int(x) for x in v),
                             tuple(1 + int(x) + s for x, s in zip(v, n)))
               for v in _AXIAL) / 6.0
    out = jnp.where(jnp.asarray(rules.node), field,
                    jnp.where(jnp.asarray(rules.interior), mean, 0.0)).reshape(-1)
    if rules.site.size:
        flat = field.reshape(-1)
        w = jnp.asarray(rules.weight, field.dtype)
        out = out.at[rules.site].set(jnp.sum(flat[rules.neighbour] * w, axis=1))
    return out
