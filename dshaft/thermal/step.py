"""One explicit heat step of the FCC thermal network, its stability limit, and the
step as the ``Simulator`` that ``dshaft.make_simulator`` returns for thermal scenes.

Per node i (capacity ``C_i = rho c V w_i``, ``V = d^3/sqrt(2)``, symmetry weight w_i):

    C_i (T_i' - T_i) = dt [sum_j G_ij (T_j - T_i) + h A_i (T_air(t) - T_i)] + Q_i

with the bond conductances ``G_ij`` of ``conduction`` and the heat released in the
step ``Q_i = w_i V phi_i [H_u C_c (alpha(t_e') - alpha(t_e)) + q dt]`` (hydration
from the change of the degree of hydration, so heat is conserved exactly, plus any
constant generation q, W/m^3). The equivalent age advances by
``exp((E/R)(1/T_r - 1/T)) dt`` (``hydration.age_rate``). Fixed nodes keep their
temperature (far field, slab faces). The step is monotone for
``dt <= C_i / (sum_j G_ij + h A_i)`` (``critical_dt``; ``d^2/(6 alpha)`` in the bulk).

Heat accounting, J, accumulated in the state: ``generated`` (Q over free nodes),
``convected`` (into the body through convection), ``fixed`` (into the body from fixed
nodes, measured as minus the heat the network delivers to them), ``stored``
(``sum C_i (T_i' - T_i)``, with C at the start of each step). The balance
``stored - generated - convected - fixed`` is round-off when the network conserves heat.

Cost per step (the 7-day shaft benchmark): hydration (exp/log) runs only in the box of
sites with phi > PHI_NEGLIGIBLE (``hydration_box``); k changes only there, so the bond
conductances are formed once per chunk (``materials.with_conductances``) and the flow
is one fused pass over the static G plus a correction for the bonds touching the box;
the heat sums read only the sites that can contribute (box, convective layer, fixed
nodes).

``dshaft.make_simulator(config, params)`` dispatches on the config's type; this
module registers ``thermal_simulator`` as the factory for ``ThermalConfig`` at
import (``dshaft`` imports ``dshaft.thermal``, which imports it), so the mechanics
package never names the thermal one. The simulator's pieces, pure functions of the
params:

- ``init(params, state) -> state``: the thermal state needs no evaluation before the
  first step (every flow is formed from temperature and age); this checks that the
  state fits the grid.
- ``pack(params, state, geometry=None, box=None) -> Carry``: the loop's own layout,
  the state plus what stays fixed during a chunk: the device ``Geometry`` (give the
  run's copy, a jit argument; None builds it from the config, as constants) and the
  ``Fields``, with the bond conductances formed once at the state's alpha
  (``materials.with_conductances``). ``box``: the static grid box hydration is
  computed in (None: the nominal ``hydration_box``; see ``run_box``).
- ``step(params, carry, dt) -> carry``: one explicit step of ``dt`` s.
- ``unpack(params, carry) -> state``.
- ``forces(params, carry, dt) -> ThermalState``: the increment of one step (the
  heat flows times dt): the right-hand side that ``step`` adds and that
  ``run_thermal``'s diffrax path integrates (``Euler`` on ``increment / dt``).
- ``energies(params, state, terms) -> {term: J}``: the heat terms of the whole body
  (the modelled part times the config's symmetry factor).
- ``backend``: ``Backend("thermal", "flat")`` (dense grid arrays, one kernel).

The carry works with the shared ``dshaft.rollout.rollout`` driver as any loop does.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft._util import concrete, working_dtype
from dshaft.errors import InputError, StabilityError
from dshaft.mechanics.simulator import Backend, Simulator, register
from dshaft.thermal import conduction, hydration
from dshaft.thermal.air import air_temperature
from dshaft.thermal.config import (
    HEAT_TERMS,
    Fields,
    Geometry,
    ThermalConfig,
    ThermalState,
    device_geometry,
    full_box,
)
from dshaft.thermal.materials import (
    hydration_degree,
    node_properties,
    prepare_fields,
    with_conductances,
)

# Concrete fraction below which a site's hydration heat (and the alpha-dependence of
# its k and rho c) is dropped: relative effects < 1e-30, far below float64 round-off.
PHI_NEGLIGIBLE = 1e-30


def hydration_box(config: ThermalConfig, params=None) -> tuple:
    """Static ((lo, hi),) * 3 grid box outside which hydration heat is negligible:
    the bounding box of the nodes with ``phi > PHI_NEGLIGIBLE``, phi from the
    scene's nominal geometry (``params=None``) or from concrete ``params``. The
    whole grid without hydration, or when the params' radius is traced."""
    if not config.hydration:
        return full_box(config)
    g = config.grid
    if config.radius_profile and params is not None:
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


def run_box(config: ThermalConfig, params) -> tuple | None:
    """The box a run computes hydration in: None (the nominal ``hydration_box``)
    when the params' concrete lies inside it, else the whole grid (a radius grown
    beyond it, or traced)."""
    nominal = hydration_box(config)
    need = hydration_box(config, params)
    inside = all(nl <= lo and hi <= nh for (nl, nh), (lo, hi) in zip(nominal, need))
    return None if inside else full_box(config)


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


@functools.lru_cache(maxsize=32)
def make_increment(config: ThermalConfig, box=None):
    """increment(params, geom, fields, state, dt) -> the ``ThermalState`` change of
    one step (module docstring), ``fields`` from ``materials.with_conductances``.

    ``box``: the grid box hydration is computed in (None = the nominal
    ``hydration_box``; ``full_box`` for the whole grid). Outside it (phi <
    PHI_NEGLIGIBLE) no hydration heat is released and the equivalent age and alpha
    keep their values (0 from the initial state: soil does not hydrate), so k is
    constant there and its bonds' conductances are formed once per chunk.
    """
    grid = config.grid
    box = hydration_box(config) if box is None else tuple(tuple(b) for b in box)
    hsl = _slices(box)
    widths = [(lo, n - hi) for (lo, hi), n in zip(box, grid.shape)]
    whole = box == full_box(config)
    pad = (lambda a: a) if whole else (lambda a: jnp.pad(a, widths))
    # Bonds whose conductance changes during a run (alpha changes in the box): the box
    # grown by one site; elsewhere G is formed once per chunk.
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
            age = state.equivalent_age[hsl] + d_age
            d_alpha = hydration_degree(config, params, age) - alpha[hsl]
            # Materialise once: the heat, the state update and the heat sum all read
            # these, and XLA would otherwise re-evaluate the exp/log per consumer.
            d_age, d_alpha = jax.lax.optimization_barrier((d_age, d_alpha))
            heat_b = (params["H_u"] * params["binder"] * d_alpha
                      + params["heat_rate"] * dt)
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
        static = fields.conductance if use_static else None
        if use_static and static is None:
            raise ValueError("fields need with_conductances for this increment")
        # Materialise the flow once: XLA would otherwise recompute the neighbour
        # gather inside every consumer.
        flow = jax.lax.optimization_barrier(
            conduction.conduction(grid, k, temp, fields.bonds, static, live))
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


def advance(state: ThermalState, increment: ThermalState) -> ThermalState:
    """The state after a step: every field plus its increment."""
    return jax.tree_util.tree_map(jnp.add, state, increment)


def critical_dt(config: ThermalConfig, params, dtype=None) -> float | None:
    """min over free nodes of C_i / (sum_j G_ij + h A_i), s, at the most demanding
    state (k at alpha = 0; rho c at alpha = alpha_u and T = 0 C for van Breugel),
    computed in ``dtype`` (the run's working dtype; None: ``dshaft.run``'s default,
    for callers outside a run). None when the params have no concrete value (under
    jit)."""
    dtype = working_dtype(dtype)
    p = {k: concrete(v) for k, v in params.items()}
    if any(v is None for v in p.values()):
        return None
    g = config.grid
    cast = {k: np.asarray(v, dtype) for k, v in p.items()}
    total, cap = _limit_arrays(config, cast, device_geometry(config, dtype))
    total = np.asarray(total) + float(p["h_conv"]) * g.air_area
    cap = np.asarray(cap)
    free = g.node & ~g.fixed & (total > 0)
    if not free.any():
        return float("inf")
    return float(np.min(cap[free] / total[free]))


@functools.partial(jax.jit, static_argnums=0)
def _limit_arrays(config: ThermalConfig, params, geom: Geometry):
    """(sum_j G_ij, C_i) at the most demanding state, for ``critical_dt``."""
    fields = prepare_fields(config, params, geom)
    zero = jnp.zeros(config.grid.shape, geom.weight.dtype)
    k, _ = node_properties(config, params, fields, zero, zero)
    alpha_u = zero + (params["alpha_u"] if config.hydration else 0.0)
    _, rho_c = node_properties(config, params, fields, zero, alpha_u)
    g = conduction.conductances(config.grid, fields.bonds, k)
    return (conduction.conductance_sum(conduction.padded(g, config.grid.periodic)),
            rho_c * fields.volume)


def check_dt(dt: float, h_crit: float | None) -> None:
    """Raise ``StabilityError`` when ``dt`` (s) exceeds the limit ``h_crit`` (s)."""
    if h_crit is not None and dt > h_crit * (1.0 + 1e-12):
        raise StabilityError(
            f"dt={dt:.6g} s exceeds the thermal stability limit {h_crit:.6g} s "
            "(C_i / (sum_j G_ij + h A_i)); use dt <= the limit or dt=None")


# --- the step as a Simulator ------------------------------------------------------

BACKEND = Backend("thermal", "flat")


@functools.partial(jax.tree_util.register_dataclass,
                   data_fields=["state", "geometry", "fields"], meta_fields=["box"])
@dataclasses.dataclass(frozen=True)
class Carry:
    """The thermal loop's layout: the evolving ``state`` and, fixed during a chunk,
    the device ``geometry``, the ``fields`` and the static hydration ``box``
    (auxiliary data of the pytree, so it is static under jit)."""

    state: ThermalState | None
    geometry: Geometry
    fields: Fields
    box: tuple | None = None

    def with_state(self, state) -> "Carry":
        return dataclasses.replace(self, state=state)


def thermal_simulator(config: ThermalConfig, shapes: dict, kernel: str) -> Simulator:
    """The ``Simulator`` of a thermal scene (the factory ``make_simulator`` calls;
    ``shapes`` is unused: the network takes any parameter shapes its laws accept)."""
    if kernel != "auto":
        raise InputError(f"kernel={kernel!r} applies to mechanics scenes; a thermal "
                         "scene has one kernel (the thermal network): use 'auto'")
    grid_shape = config.grid.shape

    def init(params, state: ThermalState) -> ThermalState:
        if tuple(jnp.shape(state.temperature)) != grid_shape:
            raise InputError(f"thermal state of shape {jnp.shape(state.temperature)} "
                             f"does not fit the grid {grid_shape}")
        return state

    def pack(params, state: ThermalState, geometry: Geometry | None = None,
             box: tuple | None = None) -> Carry:
        if geometry is None:
            geometry = device_geometry(config, jnp.result_type(state.temperature))
        fields = with_conductances(config, params,
                                   prepare_fields(config, params, geometry), state)
        return Carry(state, geometry, fields, box)

    def unpack(params, carry: Carry) -> ThermalState:
        return carry.state

    def forces(params, carry: Carry, dt) -> ThermalState:
        increment = make_increment(config, carry.box)
        return increment(params, carry.geometry, carry.fields, carry.state, dt)

    def step(params, carry: Carry, dt) -> Carry:
        return carry.with_state(advance(carry.state, forces(params, carry, dt)))

    def energies(params, state: ThermalState, terms=HEAT_TERMS) -> dict:
        for term in terms:
            checks.choice("heat term", term, HEAT_TERMS)
        return {term: config.symmetry_factor * getattr(state, term) for term in terms}

    return Simulator(init, step, pack, unpack, energies, forces, BACKEND)


register(ThermalConfig, thermal_simulator)
