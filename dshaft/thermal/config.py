"""What a thermal scene is made of: its static config, its state and device arrays.

- ``ThermalConfig`` (static, hashable by content): the grid (``geometry.Grid``), which
  physics is on (hydration, van Breugel's heat capacity, soil, a radius profile),
  the static material arrays and what the summary reports.
- ``ThermalState`` (what evolves): temperature (degC), equivalent age (s) and
  degree of hydration on every grid site, the time (s) and the heat terms (J).
- ``Geometry``: device copies of the config's static grid arrays, passed to the
  compiled step as arguments (not baked in as constants: XLA would fold every
  operation on them at compile time, and a 5 cm shaft has 1.9 M sites).
- ``Fields``: the per-site factors that stay fixed during a compiled chunk (the
  concrete fraction, the soil parts of k and rho c, node volumes, the static bond
  factors and conductances), formed once per chunk (``dshaft.thermal.step``).

Nothing here reads a global flag: arrays are built in the dtype the caller names.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.scene import StaticArrays
from dshaft.thermal.fraction import device_band
from dshaft.thermal.geometry import Grid

# The heat terms a thermal state accumulates, J (``ThermalState``).
HEAT_TERMS = ("generated", "convected", "fixed", "stored")


@dataclasses.dataclass(frozen=True, eq=False)
class ThermalConfig(StaticArrays):
    """Static description of a thermal scene.

    grid: the domain (``geometry.Grid``). hydration: mix heat on (alpha-dependent k).
    van_breugel: rho c from van Breugel's c(alpha, T) (else params["rho_c"]).
    soil: soil material present (params soil_k, soil_rho_c). concrete: (*shape) float
    static concrete fraction (with a radius profile: at the nominal radius, and
    exact outside the profile's band).
    air_times: (n,) s for a tabulated air temperature (empty = constant).
    reference_temperature: T_r of the equivalent age, degC.
    centre_nodes, surface_nodes: flat indices of (centre, surface) pairs whose
    difference the summary reports. peak_mask: nodes over which the peak is taken.
    symmetry_factor: how many copies of the modelled part make the whole body.
    dims: builder geometry as (name, value) pairs (for probes and cage_probes).
    profile: the shaft's radius profile (``dshaft.thermal.fraction.Profile``: phi
    of the band's nodes from params["radius"]), None for a static phi.
    soil_layer: (*shape) int, the soil layer of each site (layered ground; empty:
    one soil).
    """

    builder: str
    builder_args: tuple
    grid: Grid
    hydration: bool
    van_breugel: bool
    soil: bool
    concrete: np.ndarray
    air_times: np.ndarray
    reference_temperature: float
    centre_nodes: np.ndarray
    surface_nodes: np.ndarray
    peak_mask: np.ndarray
    symmetry_factor: float
    dims: tuple
    profile: Any = None
    soil_layer: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(0, np.int64))

    @property
    def radius_profile(self) -> bool:
        """Whether phi follows params["radius"] (``profile``)."""
        return self.profile is not None

    @property
    def n_particles(self) -> int:
        return int(self.grid.node.sum())

    def dim(self, name: str):
        return dict(self.dims)[name]


class ThermalState(NamedTuple):
    """temperature (degC), equivalent_age (s) and hydration (degree alpha), each of
    the grid's shape; time (s); heat terms of the modelled part, J: generated,
    convected, fixed, stored (``HEAT_TERMS``)."""

    temperature: Any
    equivalent_age: Any
    hydration: Any
    time: Any
    generated: Any
    convected: Any
    fixed: Any
    stored: Any


def initial_state(shape: tuple, temperature, dtype=np.float64) -> ThermalState:
    """A state at t = 0 with ``temperature`` (degC, scalar or of ``shape``), no
    equivalent age, no hydration and no heat exchanged: numpy arrays of ``dtype``
    (float64 for builders; ``dshaft.run`` casts to the working dtype)."""
    field = np.zeros(shape, dtype)
    zero = np.dtype(dtype).type(0.0)
    temp = np.broadcast_to(np.asarray(temperature, dtype), shape).copy()
    return ThermalState(temp, field, field.copy(), zero, zero, zero, zero, zero)


class Geometry(NamedTuple):
    """Device copies of the static grid arrays (jit arguments, not constants).

    node: float node indicator. planes: per axis a (n_a,) factor, 1/2 on a symmetry
    layer. weight: node symmetry share. area: convective area, m^2. free: bool.
    peak: bool, sites the summary's peak is taken over. concrete: the static phi
    of ``ThermalConfig``. bond_weight, air_depth: ``grid.bond_weight`` (6, *shape)
    and ``grid.air_depth`` (m) of a cut-cell grid (``Grid.cut``), None on a
    staircase one. band: the radius profile's band nodes
    (``dshaft.thermal.fraction.Band``), soil_layer: (*shape) int soil layer per
    site; None where the scene has none.
    """

    node: jax.Array
    planes: tuple
    weight: jax.Array
    area: jax.Array
    free: jax.Array
    peak: jax.Array
    concrete: jax.Array
    bond_weight: Any = None
    air_depth: Any = None
    band: Any = None
    soil_layer: Any = None


def device_geometry(config: ThermalConfig, dtype) -> Geometry:
    """The config's static arrays on the device, floats in ``dtype``."""
    g = config.grid
    band = config.profile
    return Geometry(jnp.asarray(g.node, dtype),
                    tuple(jnp.asarray(f, dtype) for f in plane_factors(g)),
                    jnp.asarray(g.weight, dtype), jnp.asarray(g.air_area, dtype),
                    jnp.asarray(g.node & ~g.fixed), jnp.asarray(config.peak_mask),
                    jnp.asarray(config.concrete, dtype),
                    *((jnp.asarray(g.bond_weight, dtype),
                       jnp.asarray(g.air_depth, dtype)) if g.cut else (None, None)),
                    band=None if band is None else device_band(band, dtype),
                    soil_layer=(jnp.asarray(config.soil_layer)
                                if config.soil_layer.size else None))


def plane_factors(grid: Grid) -> list[np.ndarray]:
    """Per axis a (n_a,) factor: 1/2 on a layer that is a symmetry plane, else 1."""
    out = []
    for a, n in enumerate(grid.shape):
        f = np.ones(n)
        if grid.mirror_low[a]:
            f[0] *= 0.5
        if grid.mirror_high[a]:
            f[-1] *= 0.5
        out.append(f)
    return out


class Fields(NamedTuple):
    """Per-site factors fixed during a compiled chunk: phi (concrete fraction), the
    soil parts of k (W/(m K)) and rho c (J/(m^3 K)), ``V w`` (m^3), the static bond
    factors (``conduction.bond_factors``) and the padded bond conductances at the
    chunk's start (``conduction.conductances``, W/K; None until formed)."""

    phi: jax.Array
    soil_k: jax.Array
    soil_rho_c: jax.Array
    volume: jax.Array
    bonds: jax.Array
    conductance: Any = None


def full_box(config: ThermalConfig) -> tuple:
    """The whole grid as a box ((0, n_x), (0, n_y), (0, n_z))."""
    return tuple((0, n) for n in config.grid.shape)
