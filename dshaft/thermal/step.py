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

Cost per step (the 7-day shaft benchmark): a compiled chunk computes on the four
simple-cubic sub-lattices (``dshaft.thermal.packed``: the nodes without the dense
grid's holes, half its memory traffic), the state converted at the chunk's ends
(``pack``/``unpack``). Hydration (exp/log) runs only in the box of sites with phi >
PHI_NEGLIGIBLE (``hydration_box``), the state holds the equivalent age and alpha
only there, and k and rho c change only there (elsewhere phi rho c_c is below the
soil's round-off): the bond conductances and the capacities are formed once per
chunk (``pack_fields``), and the flow is one fused pass over that G plus a
correction for the bonds touching the box (``Plan``). The carry holds T padded (no
pad per step), the heat sums read only the sites that can contribute (box,
convective layer, fixed nodes), and a step writes three whole-grid arrays: the
flow, the increment and the new T.

``dshaft.make_simulator(config, params)`` dispatches on the config's type; this
module registers ``thermal_simulator`` as the factory for ``ThermalConfig`` at
import (``dshaft`` imports ``dshaft.thermal``, which imports it), so the mechanics
package never names the thermal one. The simulator's pieces, pure functions of the
params:

- ``init(params, state) -> state``: the thermal state needs no evaluation before the
  first step (every flow is formed from temperature and age); this checks that the
  state fits the grid.
- ``pack(params, state, geometry=None, box=None) -> Carry``: the loop's own layout,
  the state on the sub-lattices plus what stays fixed during a chunk: the device
  ``Geometry`` (give the run's copy, a jit argument; None builds it from the
  config, as constants) and the ``PackedFields``, with the bond conductances and
  capacities formed once at the state's alpha (``materials.with_conductances``).
  ``box``: the static grid box hydration is computed in (None: the nominal
  ``hydration_box``; see ``run_box``).
- ``step(params, carry, dt) -> carry``: one explicit step of ``dt`` s.
- ``unpack(params, carry) -> state``: the dense state (the grid's shape).
- ``forces(params, carry, dt) -> ThermalState``: the increment of one step (the
  heat flows times dt) on the dense grid: what ``step`` adds. ``run_thermal``'s
  diffrax path integrates the same increment in the carry's own layout
  (``make_increment``; ``Euler`` on ``increment / dt``).
- ``energies(params, state, terms) -> {term: J}``: the heat terms of the whole body
  (the modelled part times the config's symmetry factor).
- ``backend``: ``Backend("thermal", "packed")`` (one kernel, on the sub-lattices).

The carry works with the shared ``dshaft.rollout.rollout`` driver as any loop does.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft._util import concrete, working_dtype
from dshaft.errors import InputError, StabilityError
from dshaft.mechanics.simulator import Backend, Simulator, register
from dshaft.thermal import conduction, hydration, packed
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
    concrete_reach,
    hydration_degree,
    node_properties,
    prepare_fields,
    radius_within_band,
    with_conductances,
)

# Concrete fraction below which a site's hydration heat (and the alpha-dependence of
# its k and rho c) is dropped: relative effects < 1e-30, far below float64 round-off.
PHI_NEGLIGIBLE = 1e-30


def hydration_box(config: ThermalConfig, params=None) -> tuple:
    """Static ((lo, hi),) * 3 grid box outside which hydration heat is negligible:
    the bounding box of the nodes with ``phi > PHI_NEGLIGIBLE``, phi from the
    scene's nominal geometry (``params=None``; with a radius profile, the nodes
    that can hold concrete for any radius in its band, ``materials.concrete_reach``)
    or from concrete ``params``. The whole grid without hydration, or when the
    params' radius is traced or leaves the band."""
    if not config.hydration:
        return full_box(config)
    g = config.grid
    if config.radius_profile and params is not None:
        radius = concrete(params.get("radius"))
        if radius is None or not radius_within_band(config, radius):
            return full_box(config)
    if config.radius_profile:
        live = g.node & concrete_reach(config)
    else:
        live = g.node & (np.asarray(config.concrete, float) > PHI_NEGLIGIBLE)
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


class Plan(NamedTuple):
    """The static regions of a chunk on the sub-lattices (``packed``): cell boxes,
    ((lo, hi) per axis), from the config and the hydration box.

    local: the cells of the hydration box (every cell without hydration): k, rho c
    and the heat are formed there every step, and only there does the state hold
    the equivalent age and alpha. mask: which of its sites lie in the site box
    (None: all). live: the cells whose bonds are formed afresh every step (local
    grown by a cell; ``conduction == "correct"`` only); region: the cells their
    change of G flows into (live grown by a cell). area: the cells of the
    convective sites. fixed: flat packed indices of the fixed nodes. conduction:
    "static" (k constant: G of the chunk's start), "correct" (that G plus the
    change of the live bonds) or "form" (G formed from k every step, when local is
    the whole grid).
    """

    shape: tuple
    cells: tuple
    local: tuple
    mask: np.ndarray | None
    live: tuple | None
    region: tuple | None
    area: tuple
    fixed: np.ndarray
    conduction: str

    @property
    def whole(self) -> bool:
        return self.local == tuple((0, c) for c in self.cells)


def _grow(cbox, cells) -> tuple:
    return tuple((max(lo - 1, 0), min(hi + 1, c)) for (lo, hi), c in zip(cbox, cells))


@functools.lru_cache(maxsize=32)
def chunk_plan(config: ThermalConfig, box=None) -> Plan:
    """The ``Plan`` of a chunk that computes hydration in the site ``box`` (None:
    the nominal ``hydration_box``; without hydration, and on a periodic grid with
    hydration, the whole grid: the box correction of the conductances does not
    wrap)."""
    grid = config.grid
    packed.check_grid(grid.shape, grid.periodic)
    box = hydration_box(config) if box is None else tuple(tuple(b) for b in box)
    if not config.hydration or any(grid.periodic):
        box = full_box(config)
    cells = packed.cells(grid.shape)
    local = packed.cell_box(box)
    mask = packed.box_mask(grid.shape, box)
    mode = ("static" if not config.hydration else
            "form" if local == tuple((0, c) for c in cells) else "correct")
    live = _grow(local, cells) if mode == "correct" else None
    return Plan(grid.shape, cells, local, None if mask.all() else mask, live,
                None if live is None else _grow(live, cells),
                packed.cell_box(_bounding_box(grid.air_area != 0)),
                packed.flat_index(grid.shape, np.flatnonzero(grid.node & grid.fixed)),
                mode)


class PackedFields(NamedTuple):
    """What stays fixed during a chunk, on the sub-lattices (``Plan`` for the
    boxes), formed by the simulator's ``pack`` from ``Fields`` at the chunk's start.

    free: (4, *cells) bool. capacity: (4, *cells) ``rho c V w`` at the start, J/K,
    outside ``local``, 0 in it (None when local is everything). conductance: (6, 4,
    *cells + 2) padded G at the start, W/K, valid outside ``live`` (None for
    "form"). bonds: (6, 4, ...) bond factors over ``live`` ("correct") or every cell
    ("form"), else None. k: (4, *live + 2) k at the start around ``live``
    ("correct"), else None. local: the ``Fields`` phi, soil parts and ``V w`` over
    ``local`` (bonds None). alpha: (4, *local) the constant alpha without
    hydration, else None. area: (4, *area) convective area, m^2; depth, k_area:
    the cut-cell air depth (m) and k at the start over ``area``, else None.
    start: the dense ``ThermalState`` at the start (``unpack`` keeps its values
    where the packed state holds none).
    """

    free: jax.Array
    capacity: Any
    conductance: Any
    bonds: Any
    k: Any
    local: Fields
    alpha: Any
    area: jax.Array
    depth: Any
    k_area: Any
    start: ThermalState


def _cell_slices(cbox) -> tuple:
    return (slice(None),) + tuple(slice(lo, hi) for lo, hi in cbox)


def _padded_slices(cbox, grow=0) -> tuple:
    """The cells ``cbox`` (grown by ``grow``) in an array padded by one cell."""
    return (slice(None),) + tuple(slice(lo + 1 - grow, hi + 1 + grow)
                                  for lo, hi in cbox)


def _to_cells(x, cbox, cells):
    """(4, *cbox) values placed on every cell, zero outside ``cbox``."""
    widths = [(0, 0)] + [(lo, c - hi) for (lo, hi), c in zip(cbox, cells)]
    return jnp.pad(x, widths)


def _inside(cbox, shape):
    """(4, *cells) bool: the cell lies in ``cbox`` (iota, so XLA folds nothing)."""
    inside = jnp.ones(shape, bool)
    for a, (lo, hi) in enumerate(cbox):
        i = jax.lax.broadcasted_iota(jnp.int32, shape, a + 1)
        inside = inside & (i >= lo) & (i < hi)
    return inside


_INNER = (slice(None),) + (slice(1, -1),) * 3  # the sites of a padded array


def _stored_widths(periodic) -> list:
    """The carry's padding of T: a cell of zeros beyond each free face."""
    return [(0, 0)] + [(0, 0) if wraps else (1, 1) for wraps in periodic]


def _stored_sites(periodic) -> tuple:
    return (slice(None),) + tuple(slice(None) if wraps else slice(1, -1)
                                  for wraps in periodic)


def _wrapped(t_stored, periodic):
    """The carry's T padded on its periodic axes too (their opposite faces)."""
    for a, wraps in enumerate(periodic):
        if wraps:
            width = [(0, 0)] * 4
            width[a + 1] = (1, 1)
            t_stored = jnp.pad(t_stored, width, mode="wrap")
    return t_stored


def _masked(mask, x):
    return x if mask is None else jnp.where(mask, x, 0.0)


def _intersection(a, b) -> tuple | None:
    out = tuple((max(al, bl), min(ah, bh)) for (al, ah), (bl, bh) in zip(a, b))
    return None if any(hi <= lo for lo, hi in out) else out


def _offset(inner, outer) -> tuple:
    return (0,) + tuple(i - o for (i, _), (o, _) in zip(inner, outer))


@functools.lru_cache(maxsize=32)
def make_increment(config: ThermalConfig, box=None):
    """increment(params, carry, dt) -> the change of one step (module docstring) of
    ``carry.state``, on the sub-lattices as the carry holds it (``Carry``).

    ``box``: the grid box hydration is computed in (None = the nominal
    ``hydration_box``; ``full_box`` for the whole grid). Outside it (phi <
    PHI_NEGLIGIBLE) no hydration heat is released and the equivalent age and alpha
    keep their values, so k and rho c keep theirs (phi rho c_c is below the
    round-off of the soil's rho c): the conductances and capacities of the chunk's
    start serve there, and each step forms them in the box only.
    """
    plan = chunk_plan(config, box)
    periodic = config.grid.periodic
    local = _cell_slices(plan.local)
    area = _cell_slices(plan.area)

    def conduction_flow(f: PackedFields, k_local, t_pad, temp):
        # The pass over the whole grid is materialised once: XLA would otherwise
        # recompute its neighbour reads inside every consumer.
        if plan.conduction == "form":
            k_pad = packed.pad(k_local, periodic, 1.0)
            g_pad = packed.pad(conduction.sublattice_conductances(f.bonds, k_pad,
                                                                  k_local), periodic)
            return jax.lax.optimization_barrier(
                conduction.sublattice_flow(g_pad, t_pad, temp))
        flow = jax.lax.optimization_barrier(
            conduction.sublattice_flow(f.conductance, t_pad, temp))
        if plan.conduction == "static":
            return flow
        # The change of G of the bonds held in ``live`` (where k changes, grown by a
        # cell), and its flow into ``region``: pairwise exact negatives again
        # (added in place: through a pad XLA writes out a whole-grid array).
        live, region = plan.live, plan.region
        k_around = jax.lax.dynamic_update_slice(  # f.k holds live grown by a cell
            f.k, k_local, tuple(o + (a > 0) for a, o in enumerate(
                _offset(plan.local, live))))
        g = conduction.sublattice_conductances(f.bonds, k_around, k_around[_INNER])
        change = g - f.conductance[(slice(None),) + _padded_slices(live)]
        widths = [(0, 0), (0, 0)] + [(lo - r_lo + 1, r_hi + 1 - hi)
                                     for (lo, hi), (r_lo, r_hi) in zip(live, region)]
        at = _cell_slices(region)
        correction = conduction.sublattice_flow(
            jnp.pad(change, widths), t_pad[_padded_slices(region, 1)], temp[at])
        return jax.lax.dynamic_update_slice(flow, flow[at] + correction,
                                            (0,) + tuple(lo for lo, _ in region))

    def increment(params, carry: Carry, dt):
        s, f = carry.state, carry.fields
        # The carry holds T padded by a cell of zeros (``pack_state``); a periodic
        # axis gets its wrapped faces here.
        t_pad = _wrapped(s.temperature, periodic)
        temp = t_pad[_INNER]
        t_local = temp[local]
        # Hydration (in the box): equivalent age, and heat from the change of alpha.
        if config.hydration:
            d_age = _masked(plan.mask, hydration.age_rate(
                t_local, params["E"], config.reference_temperature) * dt)
            age = s.equivalent_age + d_age
            d_alpha = _masked(plan.mask,
                              hydration_degree(config, params, age) - s.hydration)
            # Materialise once: the heat, the state update and the heat sum all read
            # these, and XLA would otherwise re-evaluate the exp/log per consumer.
            d_age, d_alpha = jax.lax.optimization_barrier((d_age, d_alpha))
            heat = (params["H_u"] * params["binder"] * d_alpha
                    + params["heat_rate"] * dt)
            heat = _masked(plan.mask, heat * f.local.phi * f.local.volume)
            alpha = s.hydration
        else:
            d_age, d_alpha = s.equivalent_age * 0.0, s.hydration * 0.0
            heat = params["heat_rate"] * dt * f.local.phi * f.local.volume
            alpha = f.alpha
        generated = jnp.sum(jnp.where(f.free[local], heat, 0.0))
        k, rho_c = node_properties(config, params, f.local, t_local, alpha)
        # Conduction through the network.
        flow = conduction_flow(f, k, t_pad, temp)
        # Convection at exposed surfaces (the area's cells only).
        air = air_temperature(config, params, s.time)
        h_area = conduction.surface_conductance(params["h_conv"], f.area, f.depth,
                                                _area_k(f, k))
        conv = h_area * (air - temp[area])
        capacity = local_capacity = rho_c * f.local.volume
        if not plan.whole:
            inside = _inside(plan.local, temp.shape)
            capacity = jnp.where(inside, _to_cells(local_capacity, plan.local,
                                                   plan.cells), f.capacity)
        free = f.free
        gained = ((flow + _to_cells(conv, plan.area, plan.cells)) * dt
                  + _to_cells(heat, plan.local, plan.cells))
        d_temp = jnp.where(free, gained / jnp.where(free, capacity, 1.0), 0.0)
        # sum C (T' - T) in two parts, so that the whole grid's C is never written
        # out: the start's C outside the box (0 in it), the box's own C in it.
        stored = jnp.sum(local_capacity * d_temp[local])
        if not plan.whole:
            stored = stored + jnp.sum(f.capacity * d_temp)
        return ThermalState(
            temperature=jnp.pad(d_temp, _stored_widths(periodic)),
            equivalent_age=d_age, hydration=d_alpha,
            time=jnp.asarray(dt, temp.dtype), generated=generated,
            convected=jnp.sum(jnp.where(free[area], conv, 0.0)) * dt,
            fixed=-jnp.sum(flow.reshape(-1)[plan.fixed]) * dt, stored=stored)

    def _area_k(f: PackedFields, k_local):
        """k over the area's cells (cut-cell grids): the start's, with the current k
        where the area meets the hydration box."""
        if f.depth is None:
            return None
        both = _intersection(plan.area, plan.local) if config.hydration else None
        if both is None:
            return f.k_area
        return jax.lax.dynamic_update_slice(
            f.k_area, k_local[(slice(None),) + tuple(
                slice(lo - l_lo, hi - l_lo) for (lo, hi), (l_lo, _) in zip(
                    both, plan.local))], _offset(both, plan.area))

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
    total, cap, k_range = _limit_arrays(config, cast, device_geometry(config, dtype))
    if g.cut:  # the film in series with the depth: largest at one end of k's range
        total = np.asarray(total) + np.maximum(*(np.asarray(
            conduction.surface_conductance(float(p["h_conv"]), g.air_area,
                                           g.air_depth, k)) for k in k_range))
    else:
        total = np.asarray(total) + float(p["h_conv"]) * g.air_area
    cap = np.asarray(cap)
    free = g.node & ~g.fixed & (total > 0)
    if not free.any():
        return float("inf")
    return float(np.min(cap[free] / total[free]))


@functools.partial(jax.jit, static_argnums=0)
def _limit_arrays(config: ThermalConfig, params, geom: Geometry):
    """(sum_j G_ij, C_i, (k at alpha = 0, k at alpha_u)) at the most demanding
    state, for ``critical_dt``."""
    fields = prepare_fields(config, params, geom)
    zero = jnp.zeros(config.grid.shape, geom.weight.dtype)
    k, _ = node_properties(config, params, fields, zero, zero)
    alpha_u = zero + (params["alpha_u"] if config.hydration else 0.0)
    k_low, rho_c = node_properties(config, params, fields, zero, alpha_u)
    g = conduction.conductances(config.grid, fields.bonds, k)
    return (conduction.conductance_sum(conduction.padded(g, config.grid.periodic)),
            rho_c * fields.volume, (k, k_low))


def check_dt(dt: float, h_crit: float | None) -> None:
    """Raise ``StabilityError`` when ``dt`` (s) exceeds the limit ``h_crit`` (s)."""
    if h_crit is not None and dt > h_crit * (1.0 + 1e-12):
        raise StabilityError(
            f"dt={dt:.6g} s exceeds the thermal stability limit {h_crit:.6g} s "
            "(C_i / (sum_j G_ij + h A_i)); use dt <= the limit or dt=None")


# --- the step as a Simulator ------------------------------------------------------

BACKEND = Backend("thermal", "packed")


@functools.partial(jax.tree_util.register_dataclass,
                   data_fields=["state", "geometry", "fields"], meta_fields=["box"])
@dataclasses.dataclass(frozen=True)
class Carry:
    """The thermal loop's layout: the evolving ``state`` on the sub-lattices (a
    ``ThermalState`` of packed arrays: temperature (4, *cells), the equivalent age
    and alpha over the hydration box's cells, the scalars as they are) and, fixed
    during a chunk, the dense device ``geometry``, the ``PackedFields`` and the
    static hydration ``box`` (auxiliary data of the pytree, so static under jit)."""

    state: ThermalState | None
    geometry: Geometry
    fields: PackedFields
    box: tuple | None = None

    def with_state(self, state) -> Carry:
        return dataclasses.replace(self, state=state)


def pack_fields(config: ThermalConfig, params, state: ThermalState, geometry: Geometry,
                box=None) -> PackedFields:
    """The ``PackedFields`` of a chunk that starts at the dense ``state``."""
    plan = chunk_plan(config, box)
    fields = with_conductances(config, params, prepare_fields(config, params, geometry),
                               state)
    k, rho_c = node_properties(config, params, fields, state.temperature,
                               state.hydration)
    periodic = config.grid.periodic
    local = Fields(packed.pack(fields.phi, 0.0, plan.local),
                   packed.pack(fields.soil_k, 1.0, plan.local),  # k > 0 beyond
                   packed.pack(fields.soil_rho_c, 0.0, plan.local),
                   packed.pack(fields.volume, 0.0, plan.local), None)
    conductance = bonds = k_around = None
    if plan.conduction != "form":
        conductance = packed.pad(packed.pack(fields.conductance[_INNER]), periodic)
    if plan.conduction == "form":
        bonds = packed.pack(fields.bonds[_INNER])
    elif plan.conduction == "correct":
        bonds = packed.pack(fields.bonds[_INNER], 0.0, plan.live)
        k_around = packed.pad(packed.pack(k, 1.0), periodic, 1.0)[
            _padded_slices(plan.live, 1)]
    depth = geometry.air_depth
    return PackedFields(
        free=packed.pack(geometry.free, False),
        capacity=None if plan.whole else jnp.where(
            _inside(plan.local, (4,) + plan.cells), 0.0,
            packed.pack(rho_c * fields.volume)),
        conductance=conductance, bonds=bonds, k=k_around, local=local,
        alpha=None if config.hydration else packed.pack(state.hydration, 0.0,
                                                        plan.local),
        area=packed.pack(geometry.area, 0.0, plan.area),
        depth=None if depth is None else packed.pack(depth, 0.0, plan.area),
        k_area=None if depth is None else packed.pack(k, 1.0, plan.area),
        start=state)


def pack_state(config: ThermalConfig, state: ThermalState, box=None) -> ThermalState:
    """The dense ``state`` on the sub-lattices, as ``Carry.state`` holds it."""
    plan = chunk_plan(config, box)

    def local(x):
        return packed.pack(x, 0.0, plan.local if config.hydration else
                           ((0, 0),) * 3)

    return state._replace(temperature=jnp.pad(packed.pack(state.temperature),
                                              _stored_widths(config.grid.periodic)),
                          equivalent_age=local(state.equivalent_age),
                          hydration=local(state.hydration))


def unpack_state(config: ThermalConfig, carry: Carry, increment: bool = False
                 ) -> ThermalState:
    """The dense state of a carry (or, ``increment``, the dense increment from one
    in the carry's layout): the start's values where the packed state holds none
    (odd sites; the age and alpha outside the hydration box), zero for an
    increment."""
    plan = chunk_plan(config, carry.box)
    s, start = carry.state, carry.fields.start

    def dense(x, base, cbox):
        base = jnp.zeros_like(base) if increment else base
        return packed.unpack_into(base, x, cbox) if x.size else base

    everything = tuple((0, c) for c in plan.cells)
    return s._replace(
        temperature=dense(s.temperature[_stored_sites(config.grid.periodic)],
                          start.temperature, everything),
        equivalent_age=dense(s.equivalent_age, start.equivalent_age, plan.local),
        hydration=dense(s.hydration, start.hydration, plan.local))


def thermal_simulator(config: ThermalConfig, shapes: dict, kernel: str) -> Simulator:
    """The ``Simulator`` of a thermal scene (the factory ``make_simulator`` calls;
    ``shapes`` is unused: the network takes any parameter shapes its laws accept)."""
    if kernel != "auto":
        raise InputError(f"kernel={kernel!r} applies to mechanics scenes; a thermal "
                         "scene has one kernel (the thermal network): use 'auto'")
    grid_shape = config.grid.shape
    packed.check_grid(grid_shape, config.grid.periodic)

    def init(params, state: ThermalState) -> ThermalState:
        if tuple(jnp.shape(state.temperature)) != grid_shape:
            raise InputError(f"thermal state of shape {jnp.shape(state.temperature)} "
                             f"does not fit the grid {grid_shape}")
        return state

    def pack(params, state: ThermalState, geometry: Geometry | None = None,
             box: tuple | None = None) -> Carry:
        if geometry is None:
            geometry = device_geometry(config, jnp.result_type(state.temperature))
        return Carry(pack_state(config, state, box),
                     geometry, pack_fields(config, params, state, geometry, box), box)

    def unpack(params, carry: Carry) -> ThermalState:
        return unpack_state(config, carry)

    def forces(params, carry: Carry, dt) -> ThermalState:
        inc = make_increment(config, carry.box)(params, carry, dt)
        return unpack_state(config, carry.with_state(inc), increment=True)

    def step(params, carry: Carry, dt) -> Carry:
        inc = make_increment(config, carry.box)(params, carry, dt)
        return carry.with_state(advance(carry.state, inc))

    def energies(params, state: ThermalState, terms=HEAT_TERMS) -> dict:
        for term in terms:
            checks.choice("heat term", term, HEAT_TERMS)
        return {term: config.symmetry_factor * getattr(state, term) for term in terms}

    return Simulator(init, step, pack, unpack, energies, forces, BACKEND)


register(ThermalConfig, thermal_simulator)
