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
from dshaft.thermal.geometry import Grid

# The heat terms a thermal state accumulates, J (``ThermalState``).
HEAT_TERMS = ("generated", "convected", "fixed", "stored")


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
    """The config's static arrays on the device, floats in ``dtype``."""
    g = config.grid
    return Geometry(jnp.asarray(g.node, dtype),
                    tuple(jnp.asarray(f, dtype) for f in plane_factors(g)),
                    jnp.asarray(g.weight, dtype), jnp.asarray(g.air_area, dtype),
                    jnp.asarray(g.node & ~g.fixed), jnp.asarray(config.peak_mask),
                    jnp.asarray(config.concrete, dtype),
                    jnp.asarray(config.node_radius, dtype), jnp.asarray(config.layer),
                    jnp.asarray(config.shaft_layer, dtype))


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
