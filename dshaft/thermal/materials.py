"""Thermal properties per grid site, and the thermal parameters' schema.

Every number a thermal scene carries is declared here once (``dshaft.params``, kind
"thermal"), with its SI unit (temperatures in degC at the API boundary), its
default (the defaults of ``Mix()`` and ``Soil()``) and a line of doc; ``dshaft.io``
writes the units into HDF5 and the builders (``dshaft.scenes.thermal``) take the
names a scene carries from the terms it uses (``scene_params``).

Per site, with concrete fraction ``phi`` (``concrete_fraction``: the config's static
field, or ``sigmoid((R[layer] - r)/w) * shaft_layer`` for a radius profile):

    k    = phi k_c(alpha) + (1 - phi) k_soil,   k_c = k_u (1.33 - 0.33 alpha)
    rho c = phi (rho c)_c + (1 - phi) (rho c)_soil

with ``k_c = k_u`` without hydration (Schindler 2002), and ``(rho c)_c`` from van
Breugel's ``c(alpha, T)`` (1997) or the constant ``rho_c``. Without soil the sites
outside the body get k = rho c = 1 (never used; keeps the harmonic mean finite).
The degree of hydration is ``alpha_u exp(-(tau/t_e)^beta)`` (Schindler & Folliard
2005; ``dshaft.thermal.hydration``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dshaft import params as schema
from dshaft.lattice import SQRT2
from dshaft.params import Param
from dshaft.thermal import conduction, hydration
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
        Param("soil_k", "W/(m K)", _SOIL.conductivity, "conductivity of the soil"),
        Param("soil_rho_c", "J/(m^3 K)", _SOIL.heat_capacity,
              "volumetric heat capacity of the soil"),
    ),
    "shaft": (
        Param("radius", "m", 0.6,
              "shaft radius per lattice layer, an (n_z,) array (phi = sigmoid((R - "
              "r)/w))"),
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
    """phi per grid site: smooth in the shaft radius where ``radius_profile``."""
    if not config.radius_profile:
        return geom.concrete
    radius = jnp.asarray(params["radius"])[geom.layer]
    phi = jax.nn.sigmoid((radius - geom.node_radius) / config.width)
    return phi * geom.shaft_layer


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
        return Fields(phi, (1.0 - phi) * params["soil_k"],
                      (1.0 - phi) * params["soil_rho_c"], volume, bonds)
    zero = jnp.zeros_like(phi)
    return Fields(phi, zero, zero, volume, bonds)


def with_conductances(config: ThermalConfig, params, fields: Fields, state) -> Fields:
    """``fields`` with the padded bond conductances at the state's alpha (and T),
    valid for the bonds outside the box where alpha changes during a chunk."""
    k, _ = node_properties(config, params, fields, state.temperature, state.hydration)
    g = conduction.conductances(config.grid, fields.bonds, k)
    return fields._replace(conductance=conduction.padded(g, config.grid.periodic))
