"""The concrete fraction of a shaft with a radius profile: the volume fraction of each
node's Voronoi cell inside the shaft, smooth and differentiable in the radius.

The shaft is ``r < R(z, theta)`` above the toe plane ``z = toe`` (cylindrical r,
theta about the axis x = y = 0). ``R`` is given at every lattice layer ``z_l`` and,
with sectors, at the sector angles ``theta_s`` (ascending in [0, 360) degrees):
``params["radius"]`` of shape (n_z,) or (n_z, S). Between them R is bilinear:
piecewise linear in z between the layers and periodic linear in theta between the
sectors (without sectors, independent of theta).

The Voronoi cell of an FCC node (spacing d, u = d/sqrt 2) is the rhombic
dodecahedron ``|x|+|y|, |y|+|z|, |x|+|z| <= u`` of volume ``2 u^3 = d^3/sqrt 2``.
It is sampled at the points of the simple cubic grid ``h (i + 1/2)`` per axis,
``h = u/m`` (``cell_samples``): that grid is invariant under the lattice's
translations, so the cells partition it exactly; a point on a face shared by n
cells counts 1/n to each (weights 1, 1/2, 1/3, 1/4), and each cell holds weight
``2 m^3`` (88 points for m = 3). Then, per node,

    phi = sum_k w_k s((z_k - toe) / w) s((R(z_k, theta_k) - r_k) / w) / sum_k w_k

with ``s`` the quintic smoothstep on [-1, 1] (C2, exactly 0 and 1 beyond, Perlin
2002) of half-width ``w`` about the sample spacing: the cell's true volume fraction
to the sampling's accuracy, and differentiable in every R it reads. (The toe plane
is static; its smoothstep only places it between the samples.) The head's layer
z = 0 holds whole cells, as the network's nodes there do, so the shaft's modelled
volume is ``pi R^2 (L + u/2)``.

A node's samples lie within ``rho_max < u`` of it across the axis, so only the
nodes of a static band about the nominal radius R0 can have phi strictly between 0
and 1 when R stays in ``limits = (R0 - band, R0 + band)``: the others get 1 (times
their layer's share above the toe) or 0 with no samples (``build``). Radii are
clipped to ``limits`` in the device evaluation (``radius_table``); ``dshaft.run``
refuses concrete radii outside them (``materials.check_radius``), so the clip acts
only on traced values, where the model then saturates.

Quarter model: a sector set symmetric about the planes x = 0 and y = 0 (invariant
under theta -> -theta and theta -> 180 - theta) is allowed, and the model uses the
mirror-symmetric part of the profile, the mean of R over the four images of each
sector (equal to R when R is symmetric; the run checks that concrete radii are).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from dshaft.errors import InputError

SUBDIVISIONS = 3  # m: sample points per u and axis (88 per cell, total weight 54)
ANGLE_TOLERANCE = 1e-9  # deg, for the mirror images of the sector angles


@functools.lru_cache(maxsize=8)
def cell_samples(m: int = SUBDIVISIONS) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (K, 3) in units of u, weights (K,) summing to 1): the sample points
    of the rhombic-dodecahedral cell at the origin (module docstring)."""
    odd = np.arange(-2 * m + 1, 2 * m, 2)  # 2 m (p / u), odd integers
    p = np.stack(np.meshgrid(odd, odd, odd, indexing="ij"), -1).reshape(-1, 3)
    pairs = ((0, 1), (1, 2), (0, 2))
    sums = np.stack([np.abs(p[:, i]) + np.abs(p[:, j]) for i, j in pairs], 1)
    inside = np.all(sums <= 2 * m, axis=1)
    # On a face |x|+|y| = u the point is as near the neighbour (+-u, +-u, 0) as the
    # origin: count the cells it is shared with.
    ties = sum((sx * p[:, i] + sy * p[:, j] == 2 * m).astype(int)
               for i, j in pairs for sx in (1, -1) for sy in (1, -1))
    weight = np.where(inside, 1.0 / (1.0 + ties), 0.0)
    keep = weight > 0
    return p[keep] / (2.0 * m), weight[keep] / weight[keep].sum()


def smoothstep(x, xp=jnp):
    """The quintic smoothstep ``6t^5 - 15t^4 + 10t^3``, t = (x + 1)/2 clipped to
    [0, 1]: 0 for x <= -1, 1 for x >= 1, C2 (Perlin 2002)."""
    t = xp.clip(0.5 * (x + 1.0), 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Profile:
    """Static description of a shaft's radius profile (host arrays; part of the
    ``ThermalConfig``, hashed by content).

    nominal: R0, m. limits: (R_lo, R_hi), m, the radii the band holds. width: w, m,
    the smoothstep's half-width. toe: z of the toe plane, m. unit: u, m. n_layers:
    n_z. angles: (S,) sector angles, degrees (empty: no angular axis,
    params["radius"] of shape (n_z,)). images: (n, S) sector permutations whose
    mean the model uses (the quarter model's mirror images; the identity alone
    otherwise). band: the band's nodes (``Band``, numpy arrays). subdivisions: m of
    ``cell_samples``.
    """

    nominal: float
    limits: tuple
    width: float
    toe: float
    unit: float
    n_layers: int
    angles: np.ndarray
    images: np.ndarray
    band: Band
    subdivisions: int = SUBDIVISIONS

    @property
    def radius_shape(self) -> tuple:
        """The shape ``params["radius"]`` must have."""
        return (self.n_layers,) if self.angles.size == 0 else (self.n_layers,
                                                               self.angles.size)


class Band(NamedTuple):
    """A profile's band arrays (numpy, or device copies from ``device_band``): flat
    grid index (B,), position (B, 3) m, layer (B,). With sectors (static: the
    samples do not move; else None): each node's window of ``window`` sectors
    from ``sector_base`` (B,), and per sample the sector at or before its angle,
    counted in the window (B, K), and the next one's weight (B, K). (The device
    copy leaves ``window`` at 0: the profile's own is the static one.)"""

    index: np.ndarray
    position: np.ndarray
    layer: np.ndarray
    sector_base: np.ndarray | None = None
    sector: np.ndarray | None = None
    sector_weight: np.ndarray | None = None
    window: int = 0


def device_band(profile: Profile, dtype) -> Band:
    b = profile.band
    if b.sector is None:
        return Band(jnp.asarray(b.index), jnp.asarray(b.position, dtype),
                    jnp.asarray(b.layer))
    return Band(jnp.asarray(b.index), jnp.asarray(b.position, dtype),
                jnp.asarray(b.layer), jnp.asarray(b.sector_base),
                jnp.asarray(b.sector), jnp.asarray(b.sector_weight, dtype))


def sector_angles(sectors) -> np.ndarray:
    """(S,) degrees from ``sectors``: an int S (360 k / S) or ascending angles in
    [0, 360). Raises ``InputError`` naming ``sectors`` otherwise."""
    if isinstance(sectors, (int, np.integer)) and not isinstance(sectors, bool):
        if sectors < 1:
            raise InputError(f"sectors={sectors!r} must be a positive number of "
                             "sectors or a sequence of angles in degrees")
        return 360.0 * np.arange(int(sectors)) / int(sectors)
    try:
        angles = np.asarray(sectors, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"sectors={sectors!r} must be an int or a sequence of angles "
                         "in degrees") from None
    if angles.ndim != 1 or angles.size < 1:
        raise InputError(f"sectors must be a 1-D sequence of angles (degrees), got "
                         f"shape {angles.shape}")
    if not np.all(np.isfinite(angles)) or angles.min() < 0 or angles.max() >= 360:
        raise InputError(f"sectors angles {angles.tolist()} must lie in [0, 360) "
                         "degrees")
    if np.any(np.diff(angles) <= 0):
        k = int(np.argmax(np.diff(angles) <= 0))
        raise InputError(f"sectors angles must be strictly ascending: "
                         f"{angles[k]:g} is followed by {angles[k + 1]:g} degrees")
    return angles


def mirror_images(angles: np.ndarray) -> np.ndarray | None:
    """(4, S) index permutations of the sector angles under the identity, theta ->
    -theta, theta -> 180 - theta and theta -> 180 + theta; None when the set is not
    invariant under them (not quarter-symmetric)."""
    maps = (lambda a: a, lambda a: -a, lambda a: 180.0 - a, lambda a: 180.0 + a)
    out = []
    for f in maps:
        image = np.mod(f(angles), 360.0)
        gap = np.abs((image[:, None] - angles[None, :] + 180.0) % 360.0 - 180.0)
        idx = np.argmin(gap, axis=1)
        if np.any(gap[np.arange(angles.size), idx] > ANGLE_TOLERANCE):
            return None
        out.append(idx)
    return np.stack(out)


def build(grid, nominal: float, length: float, band: float, width: float,
          angles: np.ndarray, images: np.ndarray,
          subdivisions: int = SUBDIVISIONS) -> tuple[Profile, np.ndarray]:
    """The profile of a shaft of radius ``nominal`` (m) from z = 0 to z = -length
    on ``grid``, and the static concrete fraction (grid shape) at the nominal radius.

    ``band`` (m): how far the radius may move from ``nominal``; ``width`` (m): the
    smoothstep's half-width; ``angles`` (S,) degrees (empty: no sectors);
    ``images``: the sector permutations averaged (``Profile.images``)."""
    u = grid.unit
    offsets, weights = cell_samples(subdivisions)
    rho_max = u * float(np.max(np.hypot(offsets[:, 0], offsets[:, 1])))
    pos = grid.positions()
    rho = np.hypot(pos[..., 0], pos[..., 1])
    n_layers = grid.shape[2]
    layer_z = grid.origin[2] + u * np.arange(n_layers)
    toe = -float(length)
    # Share of each layer's cells above the toe (the same smoothstep across it).
    toe_share = smoothstep((layer_z[:, None] + u * offsets[None, :, 2] - toe) / width,
                           np) @ weights
    lo, hi = nominal - band, nominal + band
    inside = rho + rho_max < lo - width
    outside = rho - rho_max > hi + width
    layer = np.broadcast_to(np.arange(n_layers), grid.shape)
    live = grid.node & (toe_share[layer] > 0)
    in_band = live & ~inside & ~outside
    static = np.where(live & inside, toe_share[layer], 0.0)
    flat = np.flatnonzero(in_band.reshape(-1))
    position = pos.reshape(-1, 3)[flat]
    angles = np.asarray(angles, float)
    sectors = ()
    if angles.size > 1:
        sectors = sample_sectors(angles, position[:, 0:1] + u * offsets[None, :, 0],
                                 position[:, 1:2] + u * offsets[None, :, 1])
    band_nodes = Band(flat.astype(np.int64), position,
                      layer.reshape(-1)[flat].astype(np.int64), *sectors)
    profile = Profile(
        nominal=float(nominal), limits=(float(lo), float(hi)), width=float(width),
        toe=toe, unit=float(u), n_layers=int(n_layers),
        angles=angles, images=np.asarray(images, np.int64), band=band_nodes,
        subdivisions=int(subdivisions))
    table = radius_table(profile, np.full(profile.radius_shape, float(nominal)), np)
    phi = static.reshape(-1).copy()
    phi[flat] = band_fraction(profile, band_nodes, table, np)
    return profile, phi.reshape(grid.shape)


def radius_table(profile: Profile, radius, xp=jnp):
    """The (n_z, S') table the cells read: ``radius`` of ``profile.radius_shape``
    clipped to the band's limits, averaged over the sector images (S' = max(S, 1)).
    A radius of another shape raises ``InputError`` (shapes are static: this holds
    under jit too)."""
    shape = tuple(np.shape(radius))
    if shape != profile.radius_shape:
        raise InputError(f"params['radius'] has shape {shape}; this scene needs "
                         f"{profile.radius_shape} (n_z lattice layers"
                         + (f" x {profile.angles.size} sectors)" if profile.angles.size
                            else ")"))
    table = xp.clip(radius, *profile.limits)
    if profile.angles.size == 0:
        return table[:, None]
    images = profile.images
    return sum(table[:, images[i]] for i in range(len(images))) / len(images)


def band_fraction(profile: Profile, band: Band, table, xp=jnp):
    """(B,) phi of the band's nodes (``Band``: positions, layers and the samples'
    sectors) from the ``radius_table`` ``table`` (module docstring). ``xp``: numpy
    (the builder's nominal field) or jax.numpy (the run's, differentiable in
    ``table``)."""
    position, layer = band.position, band.layer
    sector, sector_weight = band.sector, band.sector_weight
    off, w_k = cell_samples(profile.subdivisions)
    dtype = table.dtype
    u = profile.unit
    x = position[:, 0:1] + xp.asarray(u * off[:, 0], dtype)
    y = position[:, 1:2] + xp.asarray(u * off[:, 1], dtype)
    r = xp.sqrt(x * x + y * y)  # never 0: sample offsets are odd multiples of h/2
    # R(z) linear between the layers either side of each sample: the (K,) samples
    # weigh the node's layer and its two neighbours (clamped at the grid's ends),
    # static weights wz (3, K).
    c = off[:, 2]
    wz = xp.asarray(np.stack([np.maximum(-c, 0.0), 1.0 - np.abs(c),
                              np.maximum(c, 0.0)]), dtype)  # (3, K)
    near = xp.clip(layer[:, None] + np.arange(-1, 2)[None], 0, profile.n_layers - 1)
    n_s = table.shape[1]
    if n_s == 1:
        radius = table[near, 0] @ wz
    else:
        # Periodic linear in angle between a sample's sectors s0 and s0 + 1, both
        # within the node's window of M sectors from its first (static): the
        # radii are gathered per node (B, 3, M), and the samples' weights are
        # elementwise, so reverse mode scatters B x 3 x M values, not B x K x 6.
        m_win = profile.band.window  # static (the device copy holds a leaf)
        cols = xp.mod(band.sector_base[:, None] + np.arange(m_win)[None], n_s)
        rows = table[near[:, :, None], cols[:, None, :]]  # (B, 3, M)
        t = xp.asarray(sector_weight, dtype)
        after = xp.mod(sector + 1, m_win)
        radius = 0.0
        for m in range(m_win):
            weight = xp.where(sector == m, 1.0 - t, 0.0) + xp.where(after == m, t, 0.0)
            radius = radius + weight * sum(wz[j] * rows[:, j, m:m + 1]
                                           for j in range(3))
    above = smoothstep((position[:, 2:3] + xp.asarray(u * c, dtype) - profile.toe)
                       / profile.width, xp)
    inside = smoothstep((radius - r) / profile.width, xp) * above
    return inside @ xp.asarray(w_k, dtype)


def sample_sectors(angles: np.ndarray, x, y) -> tuple:
    """(base (B,), local s0 (B, K), t (B, K), window) for the samples (x, y) (B, K)
    m of B nodes (host): the sector at or before each sample's angle, counted from
    its node's first sector ``base``, and the periodic linear weight of the next
    one (R = (1 - t) R[s0] + t R[s0 + 1]); ``window``: the sectors a node spans."""
    s = angles.size
    theta = np.mod(np.degrees(np.arctan2(y, x)), 360.0)
    raw = np.searchsorted(angles, theta, side="right") - 1  # -1: before the first
    s0 = np.mod(raw, s)
    lower = np.where(raw < 0, angles[-1] - 360.0, angles[s0])
    gap = np.mod(angles[(s0 + 1) % s] - angles[s0], 360.0)
    t = (theta - lower) / np.where(gap > 0, gap, 360.0)
    # The node's first sector: the start of the shortest run of sectors (round
    # the circle) holding all its samples' s0.
    span = np.stack([np.mod(s0 - c, s).max(axis=1) for c in range(s)], axis=1)
    base = np.argmin(span, axis=1)
    local = np.mod(s0 - base[:, None], s)
    window = min(int(local.max()) + 2, s)
    return (base.astype(np.int32), local.astype(np.int32), t, window)
