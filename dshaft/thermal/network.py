"""The FCC thermal-resistance network and its explicit heat step (PHYSICS.md section 3).

Per node i (capacity ``C_i = rho c V w_i``, ``V = d^3/sqrt(2)``, symmetry weight w_i):

    C_i (T_i' - T_i) = dt [sum_j G_ij (T_j - T_i) + h A_i (T_air(t) - T_i)] + Q_i

with bond conductance ``G_ij = w_ij (d / (2 sqrt 2)) 2 k_i k_j / (k_i + k_j)`` (series /
harmonic-mean conductivity across materials; ``G = k d/(2 sqrt 2)`` reproduces the
continuum since ``sum_j e_j e_j^T = 4 d^2 I``), and the heat released in the step
``Q_i = w_i V phi_i [H_u C_c (alpha(t_e') - alpha(t_e)) + q dt]`` (hydration from the
change of the degree of hydration, so heat is conserved exactly, plus any constant
generation q, W/m^3). ``phi_i`` is the concrete fraction of the node (a smooth function
of the shaft radius in shaft scenes, 1 or 0 elsewhere); soil has its own k and rho c.
Fixed nodes keep their temperature (far field, slab faces). The step is monotone for
``dt <= C_i / (sum_j G_ij + h A_i)`` (``d^2/(6 alpha)`` in the bulk).

Heat accounting, J, accumulated in the state: ``generated`` (Q over free nodes),
``convected`` (into the body through convection), ``fixed`` (into the body from fixed
nodes, measured as minus the heat the network delivers to them), ``stored``
(``sum C_i (T_i' - T_i)``, with C at the start of each step). The balance
``stored - generated - convected - fixed`` is round-off when the network conserves heat.

Cost per step (the 7-day shaft benchmark): hydration (exp/log) runs only in the box of
sites with phi > PHI_NEGLIGIBLE (``hydration_box``); k changes only there, so the bond
conductances are formed once per solve (``with_conductances``) and the flow is one
fused pass over the static G plus a correction for the bonds touching the box; the heat
sums read only the sites that can contribute (box, convective layer, fixed nodes).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import StabilityError
from dshaft.lattice import NEIGHBOUR_VECTORS, SQRT2
from dshaft.scene import StaticArrays
from dshaft.thermal import hydration
from dshaft.thermal.geometry import HALF_VECTORS, Grid


@dataclasses.dataclass(frozen=True, eq=False)
class ThermalConfig(StaticArrays):
    """Static description of a thermal scene.

    grid: the domain (``geometry.Grid``). hydration: mix heat on (alpha-dependent k).
    van_breugel: rho c from van Breugel's c(alpha, T) (else params["rho_c"]).
    soil: soil material present (params soil_k, soil_rho_c). concrete: (*shape) float
    static concrete fraction, used when ``radius_profile`` is False.
    radius_profile: phi = sigmoid((R[layer] - r)/width) * shaft_layer, with
    node_radius (m), layer (int), shaft_layer (float) arrays and width (m).
    air_times: (n,) s for a tabulated air temperature (empty = constant).
    reference_temperature: T_r of the equivalent age, degC.
    centre_nodes, surface_nodes: flat indices of (centre, surface) pairs whose
    difference the summary reports. peak_mask: nodes over which the peak is taken.
    symmetry_factor: how many copies of the modelled part make the whole body.
    dims: builder geometry as (name, value) pairs (for probes and cage_probes).
    """

    builder: str
    builder_args: tuple
    grid: Grid
    hydration: bool
    van_breugel: bool
    soil: bool
    concrete: np.ndarray
    radius_profile: bool
    node_radius: np.ndarray
    layer: np.ndarray
    shaft_layer: np.ndarray
    width: float
    air_times: np.ndarray
    reference_temperature: float
    centre_nodes: np.ndarray
    surface_nodes: np.ndarray
    peak_mask: np.ndarray
    symmetry_factor: float
    dims: tuple

    @property
    def n_particles(self) -> int:
        return int(self.grid.node.sum())

    def dim(self, name):
        return dict(self.dims)[name]


class ThermalState(NamedTuple):
    """temperature (degC), equivalent_age (s) and hydration (degree alpha) on the
    grid; time (s); heat terms of the modelled part, J: generated, convected, fixed,
    stored."""

    temperature: jax.Array
    equivalent_age: jax.Array
    hydration: jax.Array
    time: jax.Array
    generated: jax.Array
    convected: jax.Array
    fixed: jax.Array
    stored: jax.Array


def initial_state(shape, temperature, dtype=None) -> ThermalState:
    dtype = dtype or jnp.result_type(float)
    zero = jnp.zeros((), dtype)
    field = jnp.zeros(shape, dtype)
    return ThermalState(jnp.broadcast_to(jnp.asarray(temperature, dtype), shape),
                        field, field, zero, zero, zero, zero, zero)


class Geometry(NamedTuple):
    """Device copies of the static grid arrays (jit arguments, not constants).

    node: float node indicator. planes: per axis a (n_a,) factor, 1/2 on a symmetry
    layer. weight: node symmetry share. area: convective area, m^2. free: bool.
    peak: bool, sites the summary's peak is taken over. concrete, node_radius,
    layer, shaft_layer: the material arrays of ``ThermalConfig``.
    """

    node: jax.Array
    planes: tuple
    weight: jax.Array
    area: jax.Array
    free: jax.Array
    peak: jax.Array
    concrete: jax.Array
    node_radius: jax.Array
    layer: jax.Array
    shaft_layer: jax.Array


def device_geometry(config: ThermalConfig, dtype) -> Geometry:
    g = config.grid
    return Geometry(jnp.asarray(g.node, dtype),
                    tuple(jnp.asarray(f, dtype) for f in plane_factors(g)),
                    jnp.asarray(g.weight, dtype), jnp.asarray(g.air_area, dtype),
                    jnp.asarray(g.node & ~g.fixed), jnp.asarray(config.peak_mask),
                    jnp.asarray(config.concrete, dtype),
                    jnp.asarray(config.node_radius, dtype), jnp.asarray(config.layer),
                    jnp.asarray(config.shaft_layer, dtype))


def plane_factors(grid: Grid) -> list:
    out = []
    for a, n in enumerate(grid.shape):
        f = np.ones(n)
        if grid.mirror_low[a]:
            f[0] *= 0.5
        if grid.mirror_high[a]:
            f[-1] *= 0.5
        out.append(f)
    return out


def _padded(a, periodic):
    """``a`` with one layer of padding: wrapped on periodic axes, zero elsewhere."""
    if not any(periodic):
        return jnp.pad(a, 1)
    for axis, wrap in enumerate(periodic):
        widths = [(0, 0)] * 3
        widths[axis] = (1, 1)
        a = jnp.pad(a, widths, mode="wrap" if wrap else "constant")
    return a


def _neighbour(padded, v, shape):
    """b[p] = a[p + v] as a static slice of the padded array (fuses in XLA)."""
    return jax.lax.slice(padded, tuple(1 + int(x) for x in v),
                         tuple(1 + int(x) + n for x, n in zip(v, shape)))


def _plane_factor(planes, v):
    """Product of the symmetry-plane factors of the axes a bond along v lies in."""
    f = 1.0
    for a, comp in enumerate(v):
        if comp == 0:
            f = f * planes[a].reshape([-1 if b == a else 1 for b in range(3)])
    return f


def _conductances(grid: Grid, geom: Geometry, k):
    """Yield (direction, G) for the 12 neighbour directions, W/K (harmonic mean)."""
    scale = 2.0 * grid.spacing / (2.0 * SQRT2)
    shape = k.shape
    k_pad = _padded(k, grid.periodic)
    m_pad = _padded(geom.node, grid.periodic)
    for v in NEIGHBOUR_VECTORS:
        k_q = _neighbour(k_pad, v, shape)
        w = geom.node * _neighbour(m_pad, v, shape) * _plane_factor(geom.planes, v)
        yield v, w * scale * ((k * k_q) / (k + k_q))


def neighbour_weights(grid: Grid) -> np.ndarray:
    """(12, *shape) bond weights along NEIGHBOUR_VECTORS as the network forms them
    (node * neighbour node * symmetry-plane factors); for checks against the grid."""
    geom = device_geometry_np(grid)
    m_pad = _padded(jnp.asarray(geom.node), grid.periodic)
    return np.stack([np.asarray(geom.node * _neighbour(m_pad, v, grid.shape)
                                * _plane_factor(geom.planes, v))
                     for v in NEIGHBOUR_VECTORS])


def device_geometry_np(grid: Grid) -> Geometry:
    return Geometry(grid.node.astype(float), tuple(plane_factors(grid)), grid.weight,
                    grid.air_area, grid.node & ~grid.fixed, *([None] * 5))


def conduction(grid: Grid, geom: Geometry, k, temperature, bonds=None,
               conductance=None, live=None):
    """Net heat flow into each node, W: ``sum_j G_ij (T_j - T_i)`` over the 12
    directions, ``G_ij = w_ij (d/(2 sqrt 2)) 2 k_i k_j/(k_i + k_j)``.

    A gather written as static slices (one fused pass over the grid). A bond's two
    contributions are exact negatives in floating point (same product, negated
    difference), so heat is conserved to summation round-off.

    ``bonds``: the padded static bond factors of ``bond_factors`` (else formed here
    from the node mask). ``conductance``: the padded (6, ...) G of the bonds along
    HALF_VECTORS formed once (``conductances``), valid outside the static box
    ``live`` ((lo, hi) per axis, None = empty): k changes only there, so the flow is
    the one-pass flow of the static G plus, in ``live`` grown by one site, the flow of
    the change of G (again pairwise exact negatives).
    """
    shape = temperature.shape
    if bonds is None:
        t_pad = _padded(temperature, grid.periodic)
        total = jnp.zeros_like(temperature)
        for v, g in _conductances(grid, geom, k):
            total = total + g * (_neighbour(t_pad, v, shape) - temperature)
        return total
    full = tuple((0, n) for n in shape)
    live = None if live is None or any(hi <= lo for lo, hi in live) else live
    if conductance is None or live == full or (live is not None and any(grid.periodic)):
        # G formed here, every step (the box correction below does not wrap).
        live = None
        conductance = _padded_stack(conductances(grid, bonds, k), grid.periodic)
    t_pad = _padded(temperature, grid.periodic)
    flow = _bond_flow(conductance, t_pad, temperature, (0,) * 3, shape)
    if live is None:
        return flow
    # The change of G where k changes (bonds with an end in the box: from sites in
    # ``live``), and its flow into the sites of ``live`` grown by one.
    k_pad = _padded(k, grid.periodic)
    l_lo = tuple(lo for lo, _ in live)
    l_sub = tuple(hi - lo for lo, hi in live)
    region = tuple((max(lo - 1, 0), min(hi + 1, n)) for (lo, hi), n in zip(live, shape))
    r_lo = tuple(lo for lo, _ in region)
    r_sub = tuple(hi - lo for lo, hi in region)
    # dG over ``region`` grown by one (zero outside ``live``), as a "padded" array.
    widths = [(l - (r - 1), (r + rs + 1) - (l + ls))
              for l, ls, r, rs in zip(l_lo, l_sub, r_lo, r_sub)]
    changes = []
    for b, v in enumerate(HALF_VECTORS):
        k_p = _neighbour(k_pad, l_lo, l_sub)
        k_q = _neighbour(k_pad, tuple(l + int(x) for l, x in zip(l_lo, v)), l_sub)
        g = _neighbour(bonds[b], l_lo, l_sub) * ((k_p * k_q) / (k_p + k_q))
        changes.append(jnp.pad(g - _neighbour(conductance[b], l_lo, l_sub), widths))
    t_region = jax.lax.slice(temperature, r_lo, tuple(r + s for r, s in zip(r_lo, r_sub)))
    t_sub = jax.lax.slice(t_pad, r_lo, tuple(r + s + 2 for r, s in zip(r_lo, r_sub)))
    correction = _bond_flow(jnp.stack(changes), t_sub, t_region, (0,) * 3, r_sub)
    return jax.lax.dynamic_update_slice(
        flow, jax.lax.slice(flow, r_lo, tuple(r + s for r, s in zip(r_lo, r_sub)))
        + correction, r_lo)


def _padded_stack(g, periodic):
    return jnp.stack([_padded(a, periodic) for a in g])


def _bond_flow(g_pad, t_pad, temperature, origin, shape):
    """sum over NEIGHBOUR_VECTORS of G (T_q - T_p) in one pass: G of the bond p -> p+v
    read at p (v a half vector) or at p + v (v minus one); ``g_pad``, ``t_pad``
    padded by one around the sites ``origin + [0, shape)``."""
    total = jnp.zeros_like(temperature)
    for b, v in enumerate(HALF_VECTORS):
        total = total + _neighbour(g_pad[b], origin, shape) * (
            _neighbour(t_pad, v, shape) - temperature)
    for b, v in enumerate(HALF_VECTORS):
        total = total + _neighbour(g_pad[b], -v, shape) * (
            _neighbour(t_pad, -v, shape) - temperature)
    return total


def conductances(grid: Grid, bonds, k):
    """(6, *shape) G of the bonds along HALF_VECTORS, W/K, from k per site."""
    shape = grid.shape
    k_pad = _padded(k, grid.periodic)
    out = []
    for b, v in enumerate(HALF_VECTORS):
        k_q = _neighbour(k_pad, v, shape)
        out.append(_neighbour(bonds[b], (0, 0, 0), shape) * ((k * k_q) / (k + k_q)))
    return jnp.stack(out)


def bond_factors(grid: Grid, geom: Geometry):
    """(6, *padded shape) static factor ``w_ij d/sqrt 2`` of the bond from each site
    along ``HALF_VECTORS[b]``, padded as the fields (wrapped on periodic axes)."""
    scale = 2.0 * grid.spacing / (2.0 * SQRT2)
    shape = grid.shape
    m_pad = _padded(geom.node, grid.periodic)
    out = []
    for v in HALF_VECTORS:
        w = geom.node * _neighbour(m_pad, v, shape) * _plane_factor(geom.planes, v)
        out.append(_padded(w * scale, grid.periodic))
    return jnp.stack(out)


def conductance_sum(grid: Grid, geom: Geometry, k):
    """sum_j G_ij per node, W/K."""
    return sum(g for _, g in _conductances(grid, geom, k))


def concrete_fraction(config: ThermalConfig, params, geom: Geometry):
    """phi per grid site: smooth in the shaft radius where ``radius_profile``."""
    if not config.radius_profile:
        return geom.concrete
    radius = jnp.asarray(params["radius"])[geom.layer]
    phi = jax.nn.sigmoid((radius - geom.node_radius) / config.width)
    return phi * geom.shaft_layer


def hydration_degree(config, params, equivalent_age):
    if not config.hydration:
        return jnp.zeros_like(equivalent_age)
    return hydration.degree_of_hydration(equivalent_age, params["alpha_u"],
                                         params["tau"], params["beta"])


def concrete_rho_c(config, params, temperature, alpha):
    if config.van_breugel:
        masses = {"cement": params["binder"], "water": params["water_mass"],
                  "aggregate": params["aggregate_mass"]}
        return hydration.van_breugel_rho_c(alpha, temperature, masses,
                                           params["c_cement"], params["c_aggregate"],
                                           params["c_water"])
    return params["rho_c"]


class Fields(NamedTuple):
    """Per-site factors fixed during a run (computed once per solve): phi, the
    soil parts of k and rho c, ``V w`` (m^3) and the static bond factors
    (``bond_factors``)."""

    phi: jax.Array
    soil_k: jax.Array
    soil_rho_c: jax.Array
    volume: jax.Array
    bonds: Any = None
    conductance: Any = None


def prepare_fields(config: ThermalConfig, params, geom: Geometry) -> Fields:
    phi = concrete_fraction(config, params, geom) * jnp.ones_like(geom.weight)
    volume = config.grid.spacing**3 / SQRT2 * geom.weight
    bonds = bond_factors(config.grid, geom)
    if config.soil:
        return Fields(phi, (1.0 - phi) * params["soil_k"],
                      (1.0 - phi) * params["soil_rho_c"], volume, bonds)
    zero = jnp.zeros_like(phi)
    return Fields(phi, zero, zero, volume, bonds)


def with_conductances(config, params, fields: Fields, state) -> Fields:
    """``fields`` with the bond conductances at the state's alpha (and T), for the
    bonds outside the box where alpha changes (see ``make_increment``)."""
    k, _ = node_properties(config, params, fields, state.temperature, state.hydration)
    g = conductances(config.grid, fields.bonds, k)
    return fields._replace(conductance=_padded_stack(g, config.grid.periodic))


def node_properties(config, params, fields: Fields, temperature, alpha):
    """(k W/(m K), rho c J/(m^3 K)) per site: phi-blend of concrete and soil."""
    k_c = params["k_u"] * (hydration.conductivity_factor(alpha) if config.hydration
                           else 1.0)
    rc_c = concrete_rho_c(config, params, temperature, alpha)
    phi = fields.phi
    # Without soil, sites outside the body get k = rho c = 1 (never used; keeps the
    # harmonic mean finite).
    return (phi * k_c + fields.soil_k + (1.0 - phi) * (not config.soil),
            phi * rc_c + fields.soil_rho_c + (1.0 - phi) * (not config.soil))


def air_temperature(config, params, time):
    if config.air_times.size:
        return jnp.interp(time, jnp.asarray(config.air_times), params["air_temperature"])
    return params["air_temperature"]


def full_box(config: ThermalConfig) -> tuple:
    return tuple((0, n) for n in config.grid.shape)


def hydration_box(config: ThermalConfig, params=None) -> tuple:
    """Static ((lo, hi),) * 3 grid box outside which hydration heat is negligible:
    the bounding box of the nodes with ``phi > PHI_NEGLIGIBLE``, phi from the
    scene's nominal geometry (``params=None``) or from concrete ``params``. The
    whole grid without hydration, or when the params' radius is traced."""
    if not config.hydration:
        return full_box(config)
    g = config.grid
    if config.radius_profile and params is not None:
        from dshaft._util import concrete

        radius = concrete(params.get("radius"))
        if radius is None:
            return full_box(config)
        radius = np.asarray(radius, float)[config.layer]
        z = (radius - config.node_radius) / config.width
        with np.errstate(over="ignore"):
            phi = 1.0 / (1.0 + np.exp(-z)) * config.shaft_layer
    else:
        phi = np.asarray(config.concrete, float)
    live = g.node & (phi > PHI_NEGLIGIBLE)
    return _bounding_box(live) if live.any() else full_box(config)


def run_box(config: ThermalConfig, params):
    """The box argument ``run_thermal`` gives ``compiled_chunk``: None (the nominal
    ``hydration_box``) when the params' concrete lies inside it, else the whole grid
    (a radius grown beyond it, or traced)."""
    nominal = hydration_box(config)
    need = hydration_box(config, params)
    inside = all(nl <= l and h <= nh for (nl, nh), (l, h) in zip(nominal, need))
    return None if inside else full_box(config)


# Concrete fraction below which a site's hydration heat (and the alpha-dependence of
# its k and rho c) is dropped: relative effects < 1e-30, far below float64 round-off.
PHI_NEGLIGIBLE = 1e-30


def _bounding_box(mask) -> tuple:
    if not mask.any():
        return tuple((0, 0) for _ in mask.shape)
    out = []
    for a in range(mask.ndim):
        other = tuple(b for b in range(mask.ndim) if b != a)
        idx = np.flatnonzero(mask.any(axis=other))
        out.append((int(idx[0]), int(idx[-1]) + 1))
    return tuple(out)


def _slices(box) -> tuple:
    return tuple(slice(lo, hi) for lo, hi in box)


def make_increment(config: ThermalConfig, box=None):
    """increment(params, geom, fields, state, dt) -> the state change of one step.

    ``box``: the grid box hydration is computed in (None = the nominal
    ``hydration_box``; ``full_box`` for the whole grid). Outside it (phi <
    PHI_NEGLIGIBLE) no hydration heat is released and the equivalent age and alpha
    keep their values (0 from the initial state: soil does not hydrate), so k is
    constant there and its bonds' conductances are formed once per solve.
    """
    grid = config.grid
    box = hydration_box(config) if box is None else tuple(tuple(b) for b in box)
    hsl = _slices(box)
    widths = [(lo, n - hi) for (lo, hi), n in zip(box, grid.shape)]
    whole = box == full_box(config)
    pad = (lambda a: a) if whole else (lambda a: jnp.pad(a, widths))
    # Bonds whose conductance changes during a run (alpha changes in the box): the box
    # grown by one site; elsewhere G is formed once per solve (``with_conductances``).
    if not config.hydration:
        live = None
    elif whole:
        live = full_box(config)
    else:
        live = tuple((max(lo - 1, 0), min(hi + 1, n))
                     for (lo, hi), n in zip(box, grid.shape))
    use_static = live != full_box(config)
    # Static index sets for the heat sums: convective sites, fixed nodes.
    area_sl = _slices(_bounding_box(grid.air_area != 0))
    fixed_idx = np.flatnonzero((grid.node & grid.fixed).reshape(-1))

    def increment(params, geom: Geometry, fields: Fields, state: ThermalState, dt):
        temp, alpha = state.temperature, state.hydration
        # Hydration (in the box): equivalent age, and heat from the change of alpha.
        if config.hydration:
            t_b = temp[hsl]
            d_age = hydration.age_rate(t_b, params["E"],
                                       config.reference_temperature) * dt
            d_alpha = hydration_degree(config, params, state.equivalent_age[hsl] + d_age)
            d_alpha = d_alpha - alpha[hsl]
            # Materialise once: the heat, the state update and the heat sum all read
            # these, and XLA would otherwise re-evaluate the exp/log per consumer.
            d_age, d_alpha = jax.lax.optimization_barrier((d_age, d_alpha))
            heat_b = params["H_u"] * params["binder"] * d_alpha + params["heat_rate"] * dt
            heat_b = heat_b * fields.phi[hsl] * fields.volume[hsl]
            generated = jnp.sum(jnp.where(geom.free[hsl], heat_b, 0.0))
            heat = pad(heat_b)
            d_age, d_alpha = pad(d_age), pad(d_alpha)
        else:
            d_age = d_alpha = jnp.zeros_like(temp)
            heat = params["heat_rate"] * dt * fields.phi * fields.volume
            generated = jnp.sum(jnp.where(geom.free, heat, 0.0))
        # Conduction through the network, convection at exposed surfaces.
        k, rho_c = node_properties(config, params, fields, temp, alpha)
        # Materialise the flow once: XLA would otherwise recompute the neighbour
        # gather inside every consumer.
        static = fields.conductance if use_static else None
        if use_static and static is None:
            raise ValueError("fields need with_conductances for this increment")
        flow = jax.lax.optimization_barrier(
            conduction(grid, geom, k, temp, fields.bonds, static, live))
        air = air_temperature(config, params, state.time)
        conv = params["h_conv"] * geom.area * (air - temp)
        capacity = rho_c * fields.volume
        free = geom.free
        gained = (flow + conv) * dt + heat
        d_temp = jnp.where(free, gained / jnp.where(free, capacity, 1.0), 0.0)
        conv_s = params["h_conv"] * geom.area[area_sl] * (air - temp[area_sl])
        return ThermalState(
            temperature=d_temp, equivalent_age=d_age, hydration=d_alpha,
            time=jnp.asarray(dt, temp.dtype), generated=generated,
            convected=jnp.sum(jnp.where(free[area_sl], conv_s, 0.0)) * dt,
            fixed=-jnp.sum(flow.reshape(-1)[fixed_idx]) * dt,
            stored=jnp.sum(capacity * d_temp))

    return increment


@functools.lru_cache(maxsize=32)
def stepper(config: ThermalConfig, box=None):
    """(increment, step): step(params, geom, fields, state, dt) -> next state."""
    increment = make_increment(config, box)

    def step(params, geom, fields, state, dt):
        inc = increment(params, geom, fields, state, dt)
        return jax.tree_util.tree_map(jnp.add, state, inc)

    return increment, step


def critical_dt(config: ThermalConfig, params) -> float:
    """min over free nodes of C_i / (sum_j G_ij + h A_i), s, at the most demanding
    state (k at alpha = 0; rho c at alpha = alpha_u and T = 0 C for van Breugel).
    None when the params have no concrete value (under jit)."""
    from dshaft._util import concrete

    p = {k: concrete(v) for k, v in params.items()}
    if any(v is None for v in p.values()):
        return None
    g = config.grid
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    total, cap = _limit_arrays(config, p, device_geometry(config, dtype))
    total = np.asarray(total) + float(p["h_conv"]) * g.air_area
    cap = np.asarray(cap)
    free = g.node & ~g.fixed & (total > 0)
    if not free.any():
        return float("inf")
    return float(np.min(cap[free] / total[free]))


@functools.partial(jax.jit, static_argnums=0)
def _limit_arrays(config, params, geom):
    """(sum_j G_ij, C_i) at the most demanding state, for ``critical_dt``."""
    fields = prepare_fields(config, params, geom)
    zero = jnp.zeros(config.grid.shape, geom.weight.dtype)
    k, _ = node_properties(config, params, fields, zero, zero)
    alpha_u = zero + (params["alpha_u"] if config.hydration else 0.0)
    _, rho_c = node_properties(config, params, fields, zero, alpha_u)
    return conductance_sum(config.grid, geom, k), rho_c * fields.volume


def check_dt(dt: float, h_crit) -> None:
    if h_crit is not None and dt > h_crit * (1.0 + 1e-12):
        raise StabilityError(
            f"dt={dt:.6g} s exceeds the thermal stability limit {h_crit:.6g} s "
            "(C_i / (sum_j G_ij + h A_i)); use dt <= the limit or dt=None")
