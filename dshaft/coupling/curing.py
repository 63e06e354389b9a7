"""Curing stress: the thermal model's temperatures and hydration drive the bonded
lattice's rest lengths, stiffness and strength (issue 13; PHYSICS.md 3, seed 5.3).

One lattice: the mechanics' particles are the thermal network's nodes
(``CuringConfig.nodes`` indexes the thermal grid), the shaft's and, within
``extent`` of it, the soil's. Each output interval advances the heat network by
its own explicit steps (``dshaft.thermal.run.compiled_chunk``) and then the
mechanics by one quasi-static increment (``dshaft.coupling.statics``; why
quasi-static and not dynamic: see there). Per bond:

- stiffness: each half of a bond is the modulus of its node's material times the
  lattice's geometric factor for its direction (``piles.concrete_stiffness``: a
  "100" lattice whose in-plane bonds are ``(1 - nu)/(2 nu)`` times stiffer has
  Young's modulus E and Poisson ratio nu along z); a bond is the series value of
  its halves; concrete's modulus grows with alpha (``laws.modulus``), soil's is
  constant;
- rest-length strain: the mean of its ends' ``expansion x dT`` (concrete
  ``expansion``, soil ``soil_expansion``) plus the concrete's autogenous shrinkage;
  a concrete bond carries no force before set (its tension is reset while alpha <=
  alpha_0), so its thermal strain counts from T_set;
- strength: concrete bonds ``f_t(alpha) A`` (``laws.bond_area``), shaft-soil
  bonds ``interface_strength A`` (growing with the concrete half's set), soil
  bonds unbreakable (a soil in tension is the interface's business here).

Symmetry planes of a quarter model hold the normal displacement and halve the
stiffness and strength of the bonds lying in them (the thermal grid's own
``bond_weight``). The soil lattice's outer faces (``extent`` beyond the shaft and
below the toe) are held; the head and the ground surface are free; no gravity
(the self-weight's stress is not what cracks a curing shaft).

The cracking index of a bond is its tension over its strength (0 in compression,
before set, and for unbreakable bonds); a node's is the largest of its bonds', so
it reaches 1 exactly where and when the first bond breaks.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.coupling import laws, statics
from dshaft.lattice import HALF_VECTORS, SQRT2
from dshaft.scene import StaticArrays
from dshaft.scenes.piles import stiffness_ratio

SOIL, CONCRETE, INTERFACE = 0, 1, 2
# Added to every node stress before its principal values (Pa): distinct
# eigenvalues keep eigh differentiable; a shift of at most 2.2 Pa.
SPLIT_PA = np.diag([0.0, 1.0, np.sqrt(5.0)])
GROUPS = ("centre", "cage", "surface")


@dataclasses.dataclass(frozen=True, eq=False)
class CuringConfig(StaticArrays):
    """Static description of a curing-stress scene (see the module docstring).

    thermal: the drilled shaft's ``ThermalConfig``. nodes: (N,) flat thermal-grid
    indices of the lattice's particles. position: (N, 3) m. concrete: (N,) bool.
    frame: the bond table (``statics.Frame``). kind: (B,) SOIL, CONCRETE or
    INTERFACE. factor_i, factor_j: (B,) m, each half's stiffness per unit modulus
    (N/m per Pa). weight: (B,) symmetry-plane share. area: bond area, m^2.
    share: (N,) a node's volume share of a full cell (1/2 per mirror plane).
    unit_stiffness: (B,) m, a bond's stiffness per unit modulus of its material
    (for concrete and soil bonds). poisson: (concrete, soil) Poisson ratios.
    groups: node index arrays of the centre, cage and surface regions (the middle
    of the shaft's length) whose index and stresses are recorded over time.
    section: node indices of the vertical section y = 0 (the plots').
    dims: the geometry as (name, value) pairs. mix: the ``Mix`` the scene was
    built with; temperatures: (placement, soil) degC (``dshaft.design`` varies
    them).
    """

    builder: str
    builder_args: tuple
    thermal: Any
    nodes: np.ndarray
    position: np.ndarray
    concrete: np.ndarray
    frame: statics.Frame
    kind: np.ndarray
    factor_i: np.ndarray
    factor_j: np.ndarray
    weight: np.ndarray
    area: float
    share: np.ndarray
    unit_stiffness: np.ndarray
    poisson: tuple
    groups: tuple
    section: np.ndarray
    dims: tuple
    mix: Any = None
    temperatures: tuple = ()
    rounds: int = 3

    @property
    def n_particles(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_bonds(self) -> int:
        return self.frame.n_bonds

    def dim(self, name):
        return dict(self.dims)[name]

    def param_unit(self, name: str) -> str:
        key = name.rsplit(".", 1)[-1]
        if key in laws.UNITS or self.thermal is None:
            return laws.UNITS.get(key, "")
        return self.thermal.param_unit(name)

    def updated(self, updates: dict):
        law = {k: v for k, v in updates.items() if k in laws.DEFAULTS}
        laws.check(law)
        rest = {k: v for k, v in updates.items() if k not in laws.DEFAULTS}
        thermal, rest = self.thermal.updated(rest) if rest else (self.thermal, rest)
        return dataclasses.replace(self, thermal=thermal), {**rest, **law}


def lattice(grid, concrete_fraction, box_fn, full: bool, poisson: float,
            soil_poisson: float):
    """The lattice fields of a ``CuringConfig`` (a dict: nodes, position, concrete,
    frame, kind, factor_i, factor_j, weight, share, unit_stiffness, poisson) on a
    thermal grid: the grid's nodes where ``box_fn(idx (M, 3), pos)`` is 0 (inside)
    or 1 (on the held outer faces), bonds between them along the grid's FCC
    vectors."""
    shape = grid.shape
    pos = grid.positions().reshape(-1, 3)
    idx = np.indices(shape).reshape(3, -1).T
    where = box_fn(idx, pos)
    take = grid.node.reshape(-1) & (where >= 0)
    nodes = np.flatnonzero(take)
    number = -np.ones(take.size, np.int64)
    number[nodes] = np.arange(nodes.size)
    phi = concrete_fraction.reshape(-1)[nodes]
    concrete = phi > 0.5
    bi, bj, bw, bv = [], [], [], []
    for v, vec in enumerate(HALF_VECTORS):
        other = idx[nodes] + vec
        inside = np.all((other >= 0) & (other < np.array(shape)), axis=1)
        flat_other = np.ravel_multi_index(np.where(inside[:, None], other, 0).T, shape)
        j = np.where(inside, number[flat_other], -1)
        ok = j >= 0
        bi.append(np.flatnonzero(ok))
        bj.append(j[ok])
        bw.append(_plane_weight(idx[nodes][ok], other[ok], grid, full))
        bv.append(np.full(ok.sum(), v))
    bi, bj, bw, bv = (np.concatenate(a) for a in (bi, bj, bw, bv))
    unit = HALF_VECTORS[bv] / SQRT2
    mask = np.ones((nodes.size, 3))
    mask[where[nodes] == 1] = 0.0
    share = np.ones(nodes.size)
    if not full:  # mirror planes x = 0 and y = 0 hold the normal displacement
        for axis in (0, 1):
            plane = idx[nodes][:, axis] == 0
            mask[plane, axis] = 0.0
            share[plane] *= 0.5
    frame = statics.Frame(bi.astype(np.int32), bj.astype(np.int32), unit,
                          float(grid.spacing), mask)
    in_plane = bv < 2
    factor = {True: _factors(poisson, grid.spacing), False: _factors(soil_poisson,
                                                                    grid.spacing)}
    fi = np.where(concrete[bi], np.where(in_plane, *factor[True]),
                  np.where(in_plane, *factor[False]))
    fj = np.where(concrete[bj], np.where(in_plane, *factor[True]),
                  np.where(in_plane, *factor[False]))
    kind = np.where(concrete[bi] & concrete[bj], CONCRETE,
                    np.where(concrete[bi] | concrete[bj], INTERFACE, SOIL))
    return dict(nodes=nodes, position=pos[nodes], concrete=concrete, frame=frame,
                kind=kind.astype(np.int8), factor_i=fi, factor_j=fj, weight=bw,
                share=share, unit_stiffness=bw * 2.0 * fi * fj / (fi + fj),
                poisson=(float(poisson), float(soil_poisson)))


def _factors(poisson: float, spacing: float) -> tuple:
    """(in-plane, axial) bond stiffness per unit modulus, m (``piles.concrete_
    stiffness`` with E = 1)."""
    r = stiffness_ratio(poisson)
    axial = SQRT2 * spacing * (2.0 * r + 1.0) / (4.0 * r)
    return r * axial, axial


def _plane_weight(a, b, grid, full: bool) -> np.ndarray:
    """1/2 for a bond lying in a mirror plane (both ends on x = 0 or on y = 0)."""
    w = np.ones(len(a))
    if not full:
        for axis in (0, 1):
            w = np.where((a[:, axis] == 0) & (b[:, axis] == 0), 0.5 * w, w)
    return w


# The per-particle and per-bond arrays a compiled interval reads as arguments, not
# as constants (a 5 cm shaft's would be gigabytes of constants in the program).
DEVICE_FIELDS = ("concrete", "kind", "factor_i", "factor_j", "weight", "unit_stiffness")
FRAME_FIELDS = ("bond_i", "bond_j", "unit", "mask")


def device_arrays(config: CuringConfig, dtype) -> dict:
    """The arrays of ``DEVICE_FIELDS`` and the frame's, on the device (``dtype``
    for the floats)."""
    def put(a):
        a = np.asarray(a)
        return jnp.asarray(a, dtype if a.dtype.kind == "f" else a.dtype)

    out = {k: put(getattr(config, k)) for k in DEVICE_FIELDS}
    out["frame"] = {k: put(getattr(config.frame, k)) for k in FRAME_FIELDS}
    return out


class View:
    """A config whose array fields are read from ``arrays`` (traced arguments) and
    everything else from the static config."""

    def __init__(self, static, arrays: dict):
        self._static, self._arrays = static, arrays

    def __getattr__(self, name):
        arrays = self.__dict__["_arrays"]
        if name in arrays:
            value = arrays[name]
            return View(getattr(self._static, name), value) if isinstance(
                value, dict) else value
        return getattr(self.__dict__["_static"], name)


class Carry(NamedTuple):
    """The mechanics' state between intervals."""

    tension: jax.Array  # (B,) N
    displacement: jax.Array  # (N, 3) m
    broken: jax.Array  # (B,) bool
    temperature: jax.Array  # (N,) degC at the last increment
    hydration: jax.Array  # (N,) alpha at the last increment
    stiffness: jax.Array  # (B,) N/m at the last increment
    step: jax.Array  # (N, 3) m, the last increment's displacement (CG's start)


def bond_stiffness(config: CuringConfig, p: dict, alpha):
    """(B,) N/m from the nodes' degree of hydration ``alpha`` (N,)."""
    e_node = jnp.where(config.concrete, laws.modulus(alpha, p), p["soil_modulus"])
    ki = e_node[config.frame.bond_i] * config.factor_i
    kj = e_node[config.frame.bond_j] * config.factor_j
    return config.weight * 2.0 * ki * kj / (ki + kj)


def bond_mean(config: CuringConfig, field):
    return 0.5 * (field[config.frame.bond_i] + field[config.frame.bond_j])


def bond_alpha(config: CuringConfig, alpha):
    """The concrete's alpha of each bond: the mean of its concrete ends (soil ends
    do not hydrate)."""
    a = jnp.where(config.concrete, alpha, 0.0)
    c = jnp.asarray(config.concrete, alpha.dtype)
    i, j = config.frame.bond_i, config.frame.bond_j
    return (a[i] + a[j]) / jnp.maximum(c[i] + c[j], 1.0)


def interface_strength(config: CuringConfig, p: dict, alpha_b):
    """(B,) N: the tension at which a shaft-soil bond debonds (inf for others)."""
    grown = p["interface_strength"] * laws.growth(alpha_b, p["set_degree"], 1.0)
    return jnp.where(config.kind == INTERFACE, grown * config.weight * config.area,
                     jnp.inf)


def strain_rate_terms(config: CuringConfig, p: dict, temperature, alpha_b):
    """The rest-length strain of each bond, (B,), up to a constant: thermal from the
    nodes' temperatures plus autogenous shrinkage; its change over an interval is
    what loads the increment."""
    a_node = jnp.where(config.concrete, p["expansion"], p["soil_expansion"])
    thermal = bond_mean(config, a_node * temperature)
    shrink = jnp.where(config.kind == CONCRETE, laws.shrinkage(alpha_b, p), 0.0)
    return thermal + shrink


def initial_carry(config: CuringConfig, p: dict, temperature, alpha, dtype) -> Carry:
    n, b = config.n_particles, config.n_bonds
    return Carry(jnp.zeros(b, dtype), jnp.zeros((n, 3), dtype), jnp.zeros(b, bool),
                 temperature, alpha, bond_stiffness(config, p, alpha),
                 jnp.zeros((n, 3), dtype))


def mechanics_step(config: CuringConfig, p: dict, carry: Carry, temperature, alpha,
                   tol, max_iterations):
    """One quasi-static increment to the nodes' new ``temperature`` and ``alpha``
    (N,): (new carry, observations)."""
    a_old, a_new = bond_alpha(config, carry.hydration), bond_alpha(config, alpha)
    deps = (strain_rate_terms(config, p, temperature, a_new)
            - strain_rate_terms(config, p, carry.temperature, a_old))
    # Of the interval in which a bond sets, only the part after set strains it (its
    # thermal strain counts from T_set); alpha taken linear over the interval.
    after = jnp.clip((a_new - p["set_degree"])
                     / jnp.maximum(a_new - a_old, 1e-12), 0.0, 1.0)
    deps = deps * jnp.where(config.kind == SOIL, 1.0, after)
    k_new = bond_stiffness(config, p, alpha)
    k_mid = 0.5 * (carry.stiffness + k_new)  # trapezoid over the interval
    set_now = (config.kind == SOIL) | (a_new > p["set_degree"])
    # Stress-free before set: an unset bond's (tiny) fresh-concrete tension is
    # dropped, and it cannot break.
    tension = jnp.where(set_now, carry.tension, 0.0)
    debond = interface_strength(config, p, a_new)

    def breaks(t, broken):
        index, direction, _ = cracking_index(config, p, t, broken, a_new, ~set_now)
        return crossing_bonds(config, t, broken, index, direction) | (
            set_now & (t >= debond) & ~broken)

    inc = statics.increment(config.frame, tension, carry.displacement, carry.broken,
                            k_mid, deps, breaks, config.rounds, tol, max_iterations,
                            carry.step)
    t = jnp.where(set_now, inc.tension, 0.0)
    index, _, sigma = cracking_index(config, p, t, inc.broken, a_new, ~set_now)
    newly = inc.broken & ~carry.broken
    obs = {"index": index, "newly_broken": newly, "iterations": inc.iterations,
           "residual": inc.residual,
           "stress": {g: region_stress(config, sigma, nodes)
                      for g, nodes in zip(GROUPS, config.groups)},
           "group_index": {g: jnp.max(index[nodes]) if len(nodes) else jnp.zeros(())
                           for g, nodes in zip(GROUPS, config.groups)}}
    return Carry(t, inc.displacement, inc.broken, temperature, alpha, k_new,
                 inc.step), obs


# --- node stresses from bond tensions -------------------------------------------------

_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))  # Voigt order


def _voigt_dyads(unit) -> jax.Array:
    """(B, 6): ``m`` with ``m . [e_xx, e_yy, e_zz, e_yz, e_xz, e_xy] = n . e . n``."""
    return jnp.stack([unit[:, a] * unit[:, b] * (1.0 if a == b else 2.0)
                      for a, b in _PAIRS], 1)


def lattice_moduli(poisson: float) -> np.ndarray:
    """(6, 6) elastic constants per unit Young's modulus of the "100" lattice whose
    in-plane bonds are ``r = (1 - nu)/(2 nu)`` times stiffer (``piles.
    concrete_stiffness``; engineering shear strains): C33 = 2c, C13 = C44 = c,
    C11 = c (1 + r), C12 = C66 = c r, c = (2 r + 1)/(4 r)."""
    r = stiffness_ratio(poisson)
    c = (2.0 * r + 1.0) / (4.0 * r)
    m = np.zeros((6, 6))
    m[0, 0] = m[1, 1] = c * (1.0 + r)
    m[2, 2] = 2.0 * c
    m[0, 1] = m[1, 0] = c * r
    m[0, 2] = m[2, 0] = m[1, 2] = m[2, 1] = c
    m[3, 3] = m[4, 4] = c
    m[5, 5] = c * r
    return m


def node_stress(config: CuringConfig, tension, broken, unset=None, field=None):
    """(N, 3, 3) stress at each concrete node, Pa, tension positive (0 at soil
    nodes): the homogeneous stress whose bond tensions best fit the intact concrete
    bonds of the node's patch (its own bonds and its neighbours'): least squares
    over ``n . eps . n = t / (k_hat L0)``, ``k_hat`` a bond's stiffness per unit
    modulus, then ``sigma = C_hat eps``. Exact for a homogeneous state at every
    node, free faces, edges and the symmetry axis included (a node's own bonds
    alone leave an edge's or the axis's strain undetermined, and their Love-Weber
    average falls short by the bonds a surface node lacks); a field varying over a
    spacing is smoothed over that patch. Broken bonds are left out (a crack's faces
    carry no normal stress), and so are ``unset`` ones (B,) bool: a bond that has
    not set carries no stress whatever its strain, so its zero says nothing of the
    strain of its set neighbours. With ``field`` (B,), also returns its mean over
    each node's patch with the same weights (the patch's degree of hydration, for
    a strength that belongs to the same bonds as the stress)."""
    frame = config.frame
    dtype = tension.dtype
    i, j = frame.bond_i, frame.bond_j
    out = broken if unset is None else broken | unset
    w = jnp.where(jnp.asarray(config.kind == CONCRETE) & ~out,
                  jnp.asarray(config.weight, dtype), 0.0)
    m = jnp.asarray(_voigt_dyads(frame.unit), dtype)
    s = tension / (jnp.asarray(config.unit_stiffness, dtype) * frame.length)
    n = config.n_particles

    def patch(per_bond):  # each node's own bonds, then its neighbours' sums
        own = jnp.zeros((n,) + per_bond.shape[1:], dtype).at[i].add(per_bond).at[
            j].add(per_bond)
        return own + jnp.zeros_like(own).at[i].add(own[j]).at[j].add(own[i])

    normal = patch(w[:, None, None] * m[:, :, None] * m[:, None, :])
    vec = patch((w * s)[:, None] * m)
    ridge = 1e-9 * jnp.trace(normal, axis1=1, axis2=2)[:, None, None] / 6.0 + 1e-30
    strain = jnp.linalg.solve(normal + ridge * jnp.eye(6, dtype=dtype), vec[..., None])
    moduli = jnp.asarray(lattice_moduli(config.poisson[0]), dtype)
    engineering = jnp.asarray([1.0, 1.0, 1.0, 2.0, 2.0, 2.0], dtype)[:, None]
    v = (moduli @ (strain * engineering))[..., 0]
    v = jnp.where(jnp.asarray(config.concrete)[:, None], v, 0.0)
    sigma = jnp.stack([jnp.stack([v[:, 0], v[:, 5], v[:, 4]], -1),
                       jnp.stack([v[:, 5], v[:, 1], v[:, 3]], -1),
                       jnp.stack([v[:, 4], v[:, 3], v[:, 2]], -1)], -2)
    if field is None:
        return sigma
    total = patch(w)
    mean = patch(w * field) / jnp.where(total > 0, total, 1.0)
    return sigma, mean


def cracking_index(config: CuringConfig, p: dict, tension, broken, alpha_b,
                   unset=None):
    """(index (N,), principal direction (N, 3), node stress (N, 3, 3) Pa): the
    largest principal stress of each
    concrete node's patch (``node_stress``) over the tensile strength at the
    patch's mean degree of hydration ``alpha_b`` (B,) (0 where that strength is 0,
    before set, and at soil nodes): stress and strength of the same bonds, so that
    a node that has just set does not borrow its set neighbours' stress against
    its own near-zero strength."""
    sigma, alpha = node_stress(config, tension, broken, unset, alpha_b)
    strength = laws.tensile_strength(alpha, p)
    # Eigenvalues split by a few Pa: equal ones (a node at rest, a uniaxial state)
    # would make eigh's derivative 0 x inf.
    split = jnp.asarray(SPLIT_PA, sigma.dtype)
    values, vectors = jnp.linalg.eigh(sigma + split)
    top = values[:, -1]
    ok = jnp.asarray(config.concrete) & (strength > 0)
    index = jnp.where(ok, jnp.maximum(top, 0.0) / jnp.where(ok, strength, 1.0), 0.0)
    return index, vectors[:, :, -1], sigma


def crossing_bonds(config: CuringConfig, tension, broken, index, direction):
    """(B,) bool: intact concrete bonds in tension at a node whose index reached 1,
    within 45 degrees of its principal direction (the bonds a crack normal to it
    cuts)."""
    frame = config.frame
    n = jnp.asarray(frame.unit, tension.dtype)
    cut = np.cos(np.pi / 4) - 1e-6

    def at(end):
        return (index[end] >= 1.0) & (jnp.abs(jnp.sum(n * direction[end], 1)) >= cut)

    return (jnp.asarray(config.kind == CONCRETE) & ~broken & (tension > 0)
            & (at(frame.bond_i) | at(frame.bond_j)))


def region_stress(config: CuringConfig, sigma, nodes):
    """(radial, hoop, axial) mean stress, Pa, of a region's nodes from the node
    stresses ``sigma`` (N, 3, 3) (``node_stress``), each node's tensor turned to its
    own cylindrical axes."""
    if not len(nodes):
        return jnp.zeros(3, sigma.dtype)
    sig = sigma[nodes]
    pos = config.position[nodes]
    r = np.hypot(pos[:, 0], pos[:, 1])
    safe = np.where(r > 0, r, 1.0)
    er = np.stack([np.where(r > 0, pos[:, 0] / safe, 1.0),
                   np.where(r > 0, pos[:, 1] / safe, 0.0), np.zeros(len(nodes))], 1)
    et = np.stack([-er[:, 1], er[:, 0], np.zeros(len(nodes))], 1)
    ez = np.tile([0.0, 0.0, 1.0], (len(nodes), 1))
    comps = [jnp.einsum("ni,nij,nj->n", jnp.asarray(e), sig, jnp.asarray(e))
             for e in (er, et, ez)]
    return jnp.stack([jnp.mean(c) for c in comps])
