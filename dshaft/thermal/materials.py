"""Thermal properties per grid site, and the thermal parameters' schema.

Every number a thermal scene carries is declared here once (``dshaft.params``, kind
"thermal"), with its SI unit (temperatures in degC at the API boundary), its
default (the defaults of ``Mix()`` and ``Soil()``) and a line of doc; ``dshaft.io``
writes the units into HDF5 and the builders (``dshaft.scenes.thermal``) take the
names a scene carries from the terms it uses (``scene_params``).

Per site, with concrete fraction ``phi`` (``concrete_fraction``: the config's static
field, or for a radius profile the volume fraction of the node's cell inside the
shaft, ``dshaft.thermal.fraction``):

    k    = phi k_c(alpha) + (1 - phi) k_soil,   k_c = k_u (1.33 - 0.33 alpha)
    rho c = phi (rho c)_c + (1 - phi) (rho c)_soil

with ``k_c = k_u`` without hydration (Schindler 2002), and ``(rho c)_c`` from van
Breugel's ``c(alpha, T)`` (1997) or the constant ``rho_c``. Without soil the sites
outside the body get k = rho c = 1 (never used; keeps the harmonic mean finite).
Layered ground (``SoilLayer``): ``soil_k``, ``soil_rho_c`` are (n_layers,) arrays
and each site takes the values of the layer its centre lies in
(``ThermalConfig.soil_layer``; no sub-cell fraction across a layer boundary).
The degree of hydration is ``alpha_u exp(-(tau/t_e)^beta)`` (Schindler & Folliard
2005; ``dshaft.thermal.hydration``).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft import params as schema
from dshaft._util import concrete
from dshaft.errors import InputError
from dshaft.lattice import SQRT2
from dshaft.params import Param
from dshaft.thermal import conduction, fraction, hydration
from dshaft.thermal.config import Fields, Geometry, ThermalConfig

KIND = "thermal"

_MIX = hydration.Mix()
_MIX_PARAMS = _MIX.parameters()
_MIX_MASSES = _MIX.masses()
_SOIL = hydration.Soil()

TERMS = {
    "conduction": (
        Param("k_u", "W/(m K)", _MIX.k_u,
              "conductivity of hardened concrete (k_u (1.33 - 0.33 alpha) while "
              "hydrating)"),
        Param("rho_c", "J/(m^3 K)", 2.4e6,
              "volumetric heat capacity of the concrete (unused with van Breugel's "
              "c(alpha, T))"),
    ),
    "generation": (
        Param("heat_rate", "W/m^3", 0.0, "constant heat generation in the concrete"),
    ),
    "convection": (
        Param("h_conv", "W/(m^2 K)", 10.0, "film coefficient at exposed surfaces"),
        Param("air_temperature", "degC", 25.0,
              "air temperature; an (n,) array at config.air_times for a series"),
    ),
    "hydration": (
        Param("H_u", "J/kg", _MIX_PARAMS["H_u"],
              "total heat of hydration of the binder (Schindler & Folliard 2005)"),
        Param("alpha_u", "1", _MIX_PARAMS["alpha_u"], "ultimate degree of hydration"),
        Param("tau", "s", _MIX_PARAMS["tau"], "hydration time parameter"),
        Param("beta", "1", _MIX_PARAMS["beta"], "hydration shape parameter"),
        Param("E", "J/mol", _MIX_PARAMS["E"],
              "activation energy of the equivalent age (Arrhenius)"),
        Param("binder", "kg/m^3", _MIX.binder, "cementitious content C_c"),
    ),
    "van_breugel": (
        Param("water_mass", "kg/m^3", _MIX_MASSES["water"], "water content W_w"),
        Param("aggregate_mass", "kg/m^3", _MIX_MASSES["aggregate"],
              "aggregate content W_a"),
        Param("c_cement", "J/(kg K)", _MIX.c_cement, "specific heat of the cement"),
        Param("c_aggregate", "J/(kg K)", _MIX.c_aggregate,
              "specific heat of the aggregate"),
        Param("c_water", "J/(kg K)", _MIX.c_water, "specific heat of water"),
    ),
    "soil": (
        Param("soil_k", "W/(m K)", _SOIL.conductivity,
              "conductivity of the soil (an (n_layers,) array for layered ground)"),
        Param("soil_rho_c", "J/(m^3 K)", _SOIL.heat_capacity,
              "volumetric heat capacity of the soil (an (n_layers,) array for "
              "layered ground)"),
    ),
    "shaft": (
        Param("radius", "m", 0.6,
              "shaft radius per lattice layer, an (n_z,) array, or (n_z, S) at S "
              "sector angles (dshaft.thermal.fraction)"),
    ),
}
for _term, _params in TERMS.items():
    schema.register(KIND, _term, _params)


def scene_params(terms, **values) -> dict:
    """The params of a scene that uses ``terms`` (names of ``TERMS``): every name
    those terms declare, from ``values`` (kept as given) or the schema's default.
    A value no term declares raises ``KeyError``."""
    names = [p for t in terms for p in TERMS[t]]
    unknown = sorted(set(values) - {p.name for p in names})
    if unknown:
        raise KeyError(f"no thermal parameter named {unknown[0]!r} in terms {terms}")
    return {p.name: values.get(p.name, p.default) for p in names}


def concrete_fraction(config: ThermalConfig, params, geom: Geometry):
    """phi per grid site (grid shape): the static field, or with a radius profile
    the cells' volume fractions inside ``params["radius"]`` (``fraction``; smooth
    and differentiable in the radius)."""
    if not config.radius_profile:
        return geom.concrete
    profile = config.profile
    table = fraction.radius_table(profile, jnp.asarray(params["radius"],
                                                       geom.concrete.dtype))
    phi = fraction.band_fraction(profile, geom.band, table)
    return geom.concrete.reshape(-1).at[geom.band.index].set(phi).reshape(
        geom.concrete.shape)


def concrete_reach(config: ThermalConfig) -> np.ndarray:
    """(grid shape) bool: the sites whose phi can exceed 0 (for a radius profile,
    with any radius inside its band's limits)."""
    reach = np.asarray(config.concrete) > 0
    if config.radius_profile:
        flat = reach.reshape(-1).copy()
        flat[config.profile.band.index] = True
        reach = flat.reshape(reach.shape)
    return reach


def radius_within_band(config: ThermalConfig, radius) -> bool:
    """Whether a concrete radius lies inside the profile's band limits."""
    lo, hi = config.profile.limits
    r = np.asarray(radius, float)
    return bool(np.all((r >= lo) & (r <= hi)))


def check_radius(config: ThermalConfig, params) -> None:
    """Raise ``InputError`` for a radius the scene cannot model: of the wrong shape,
    not finite, outside the band's limits, or (quarter model) not mirror-symmetric.
    Values that are traced (no concrete value) are checked for their shape only."""
    if not config.radius_profile or "radius" not in params:
        return
    profile = config.profile
    shape = tuple(np.shape(params["radius"]))
    if shape != profile.radius_shape:
        fraction.radius_table(profile, np.zeros(shape), np)  # raises, naming shapes
    radius = concrete(params["radius"])
    if radius is None:
        return
    lo, hi = profile.limits
    bad = ~((radius >= lo) & (radius <= hi))
    if np.any(bad):
        k = np.unravel_index(int(np.argmax(bad)), radius.shape)
        raise InputError(
            f"params['radius'][{', '.join(map(str, k))}] = {radius[k]:.4g} m lies "
            f"outside the band [{lo:.4g}, {hi:.4g}] m the scene was built for; "
            "build it with a wider band= (drilled_shaft)")
    if len(profile.images) > 1:
        sym = np.asarray(fraction.radius_table(profile, radius, np))
        gap = np.abs(sym - radius)
        if np.max(gap) > 1e-9 * profile.nominal:
            layer, s = np.unravel_index(int(np.argmax(gap)), gap.shape)
            raise InputError(
                f"params['radius'][{layer}, {s}] = {radius[layer, s]:.6g} m (sector "
                f"{profile.angles[s]:g} deg) differs from its mirror images: a "
                "quarter model needs radii symmetric about x = 0 and y = 0; build "
                "with symmetry='full'")


@hydration._strict_keywords
@dataclasses.dataclass(frozen=True)
class SoilLayer:
    """A soil layer of layered ground, below the first (a ``Soil``): it holds the
    sites at or below its top plane (down to the next layer's).

    top: depth of its top at the shaft's axis (x = y = 0), m below the ground
    surface (> 0). conductivity: k, W/(m K). heat_capacity: rho c, J/(m^3 K).
    dip: the top plane's dip, degrees (0 <= dip < 90), down towards the azimuth
    ``dip_direction`` (degrees from +x): its depth at (x, y) is
    ``top + (x cos(dip_direction) + y sin(dip_direction)) tan(dip)``.
    """

    top: float
    conductivity: float
    heat_capacity: float
    dip: float = 0.0
    dip_direction: float = 0.0

    def __post_init__(self):
        checks.scalars(top=self.top, conductivity=self.conductivity,
                       heat_capacity=self.heat_capacity, dip=self.dip,
                       dip_direction=self.dip_direction)
        checks.positive("SoilLayer.top", self.top, "m")
        checks.positive("SoilLayer.conductivity", self.conductivity, "W/(m K)")
        checks.positive("SoilLayer.heat_capacity", self.heat_capacity, "J/(m^3 K)")
        checks.in_range("SoilLayer.dip", self.dip, 0.0, 90.0, high_open=True)

    def top_depth(self, x, y):
        """Depth (m below the ground) of the layer's top at (x, y) m."""
        a = math.radians(self.dip_direction)
        return self.top + (x * math.cos(a) + y * math.sin(a)) * math.tan(
            math.radians(self.dip))


def soil_layer_index(layers, positions) -> np.ndarray:
    """(...) int: the layer each point of ``positions`` (..., 3) m (z up, ground at
    z = 0) lies in: 0 for the first (the ``Soil``), else the last of ``layers``
    (``SoilLayer``s after the first) whose top lies at or above the point."""
    depth = -positions[..., 2]
    index = np.zeros(positions.shape[:-1], np.int64)
    for k, layer in enumerate(layers, start=1):
        top = layer.top_depth(positions[..., 0], positions[..., 1])
        index = np.where(depth >= top - 1e-9, k, index)
    return index


def soil_fields(config: ThermalConfig, params, geom: Geometry, phi):
    """The soil parts ``(1 - phi) k_soil`` and ``(1 - phi) (rho c)_soil`` per site;
    with layered ground each site's values from its layer (``soil_k`` and
    ``soil_rho_c`` of shape (n_layers,): another shape raises ``InputError``)."""
    k, rc = params["soil_k"], params["soil_rho_c"]
    if config.soil_layer.size:
        n = int(config.soil_layer.max()) + 1
        for name, value in (("soil_k", k), ("soil_rho_c", rc)):
            if tuple(jnp.shape(value)) != (n,):
                raise InputError(f"params[{name!r}] has shape {jnp.shape(value)}; "
                                 f"this layered ground needs ({n},), one per layer")
        k = jnp.asarray(k)[geom.soil_layer]
        rc = jnp.asarray(rc)[geom.soil_layer]
    return (1.0 - phi) * k, (1.0 - phi) * rc


def hydration_degree(config: ThermalConfig, params, equivalent_age):
    """alpha(t_e) (0 everywhere without hydration)."""
    if not config.hydration:
        return jnp.zeros_like(equivalent_age)
    return hydration.degree_of_hydration(equivalent_age, params["alpha_u"],
                                         params["tau"], params["beta"])


def concrete_rho_c(config: ThermalConfig, params, temperature, alpha):
    """(rho c)_c of the concrete, J/(m^3 K): van Breugel's or the constant."""
    if config.van_breugel:
        masses = {"cement": params["binder"], "water": params["water_mass"],
                  "aggregate": params["aggregate_mass"]}
        return hydration.van_breugel_rho_c(alpha, temperature, masses,
                                           params["c_cement"], params["c_aggregate"],
                                           params["c_water"])
    return params["rho_c"]


def node_properties(config: ThermalConfig, params, fields: Fields, temperature, alpha):
    """(k W/(m K), rho c J/(m^3 K)) per site: phi-blend of concrete and soil."""
    k_c = params["k_u"] * (hydration.conductivity_factor(alpha) if config.hydration
                           else 1.0)
    rc_c = concrete_rho_c(config, params, temperature, alpha)
    phi = fields.phi
    return (phi * k_c + fields.soil_k + (1.0 - phi) * (not config.soil),
            phi * rc_c + fields.soil_rho_c + (1.0 - phi) * (not config.soil))


def prepare_fields(config: ThermalConfig, params, geom: Geometry) -> Fields:
    """The per-site factors of a run that do not depend on the state: phi, the soil
    parts of k and rho c, node volumes ``V w = d^3 w / sqrt 2`` and bond factors."""
    phi = concrete_fraction(config, params, geom) * jnp.ones_like(geom.weight)
    volume = float(config.grid.spacing**3 / SQRT2) * geom.weight
    bonds = conduction.bond_factors(config.grid, geom)
    if config.soil:
        return Fields(phi, *soil_fields(config, params, geom, phi), volume, bonds)
    zero = jnp.zeros_like(phi)
    return Fields(phi, zero, zero, volume, bonds)


def with_conductances(config: ThermalConfig, params, fields: Fields, state) -> Fields:
    """``fields`` with the padded bond conductances at the state's alpha (and T),
    valid for the bonds outside the box where alpha changes during a chunk."""
    k, _ = node_properties(config, params, fields, state.temperature, state.hydration)
    g = conduction.conductances(config.grid, fields.bonds, k)
    return fields._replace(conductance=conduction.padded(g, config.grid.periodic))
