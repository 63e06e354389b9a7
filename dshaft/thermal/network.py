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
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import StabilityError
from dshaft.lattice import NEIGHBOUR_VECTORS, SQRT2
from dshaft.scene import StaticArrays
from dshaft.thermal import hydration
from dshaft.thermal.geometry import Grid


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
    kind: str = "thermal"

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


def conduction(grid: Grid, geom: Geometry, k, temperature):
    """Net heat flow into each node, W: ``sum_j G_ij (T_j - T_i)`` over the 12
    directions, ``G_ij = w_ij (d/(2 sqrt 2)) 2 k_i k_j/(k_i + k_j)``.

    A gather written as static slices (one fused pass over the grid). A bond's two
    contributions are exact negatives in floating point (same product, negated
    difference), so heat is conserved to summation round-off.
    """
    t_pad = _padded(temperature, grid.periodic)
    total = jnp.zeros_like(temperature)
    for v, g in _conductances(grid, geom, k):
        total = total + g * (_neighbour(t_pad, v, temperature.shape) - temperature)
    return total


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
    soil parts of k and rho c, and ``V w`` (m^3)."""

    phi: jax.Array
    soil_k: jax.Array
    soil_rho_c: jax.Array
    volume: jax.Array


def prepare_fields(config: ThermalConfig, params, geom: Geometry) -> Fields:
    phi = concrete_fraction(config, params, geom) * jnp.ones_like(geom.weight)
    volume = config.grid.spacing**3 / SQRT2 * geom.weight
    if config.soil:
        return Fields(phi, (1.0 - phi) * params["soil_k"],
                      (1.0 - phi) * params["soil_rho_c"], volume)
    zero = jnp.zeros_like(phi)
    return Fields(phi, zero, zero, volume)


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


def make_increment(config: ThermalConfig):
    """increment(params, geom, fields, state, dt) -> the state change of one step."""
    grid = config.grid

    def increment(params, geom: Geometry, fields: Fields, state: ThermalState, dt):
        temp, alpha = state.temperature, state.hydration
        # Hydration: equivalent age, and heat from the change of alpha (exact).
        if config.hydration:
            d_age = hydration.age_rate(temp, params["E"],
                                       config.reference_temperature) * dt
            d_alpha = hydration_degree(config, params, state.equivalent_age + d_age)
            d_alpha = d_alpha - alpha
            # Materialise once: the heat, the state update and the heat sum all read
            # these, and XLA would otherwise re-evaluate the exp/log per consumer.
            d_age, d_alpha = jax.lax.optimization_barrier((d_age, d_alpha))
            heat = params["H_u"] * params["binder"] * d_alpha + params["heat_rate"] * dt
        else:
            d_age = d_alpha = jnp.zeros_like(temp)
            heat = params["heat_rate"] * dt
        heat = jax.lax.optimization_barrier(heat * fields.phi * fields.volume)
        # Conduction through the network, convection at exposed surfaces.
        k, rho_c = node_properties(config, params, fields, temp, alpha)
        # Materialise the flow once: XLA would otherwise recompute the 12-neighbour
        # gather inside every reduction that reads it (measured 3x slower).
        flow = jax.lax.optimization_barrier(conduction(grid, geom, k, temp))
        conv = params["h_conv"] * geom.area * (
            air_temperature(config, params, state.time) - temp)
        capacity = rho_c * fields.volume
        free = geom.free
        gained = (flow + conv) * dt + heat
        d_temp = jnp.where(free, gained / jnp.where(free, capacity, 1.0), 0.0)
        d_temp, capacity = jax.lax.optimization_barrier((d_temp, capacity))
        return ThermalState(
            temperature=d_temp, equivalent_age=d_age, hydration=d_alpha,
            time=jnp.asarray(dt, temp.dtype),
            generated=jnp.sum(jnp.where(free, heat, 0.0)),
            convected=jnp.sum(jnp.where(free, conv, 0.0)) * dt,
            fixed=-jnp.sum(jnp.where(free, 0.0, flow)) * dt,
            stored=jnp.sum(capacity * d_temp))

    return increment


@functools.lru_cache(maxsize=32)
def stepper(config: ThermalConfig):
    """(increment, step): step(params, geom, fields, state, dt) -> next state."""
    increment = make_increment(config)

    def step(params, geom, fields, state, dt):
        inc = increment(params, geom, fields, state, dt)
        return jax.tree_util.tree_map(jnp.add, state, inc)

    return increment, step


def critical_dt(config: ThermalConfig, params) -> float:
    """min over free nodes of C_i / (sum_j G_ij + h A_i), s, at the most demanding
    state (k at alpha = 0; rho c at alpha = alpha_u and T = 0 C for van Breugel).
    None when the params have no concrete value (under jit)."""
    from dshaft.timestep import concrete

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
