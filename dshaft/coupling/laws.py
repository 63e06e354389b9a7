"""Early-age material laws of the curing-stress coupling (PHYSICS.md section 3).

- Growth with the degree of hydration ``alpha`` (PHYSICS.md 3, after Schindler
  2002 and De Schutter & Taerwe 1996): ``X(alpha) = X_inf ((alpha - alpha_0) /
  (1 - alpha_0))^n`` for ``alpha > alpha_0`` and 0 before set; exponents ``n`` about
  0.5-0.6 for the modulus and 1 for the tensile strength. ``alpha_0``
  (``set_degree``) is the degree of hydration at set: the concrete is stress-free
  before it, so its thermal strain counts from ``T_set``, the temperature when it
  set.
- Before set the concrete keeps a small residual modulus,
  ``FRESH_MODULUS_FRACTION`` of ``E_inf``, so that the quasi-static problem stays
  regular (a fluid has no shear stiffness); the stress it picks up is that
  fraction of the hardened one and is reported with the rest.
- Early-age creep as an effective-modulus factor (ACI 207.2R's "sustained
  modulus"): the stress increments use ``E(alpha) / (1 + phi)``, ``phi`` =
  ``creep_coefficient`` (0: elastic).
- Autogenous shrinkage (optional): the strain ``-eps_as (alpha - alpha_0)/(1 -
  alpha_0)`` after set, ``eps_as`` = ``autogenous_shrinkage`` (> 0 shrinks).

Stress from the history is incremental (hypo-elastic ageing): over a time step the
bond force changes by the current stiffness times the change of its mechanical
strain, so a bond that stiffens without straining carries no new stress
(``dshaft.coupling.statics``).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.errors import InputError

FRESH_MODULUS_FRACTION = 1e-3


def growth(alpha, set_degree, exponent):
    """``((alpha - alpha_0)/(1 - alpha_0))^n`` for alpha > alpha_0, else 0, with
    finite gradients at and before set (double where)."""
    x = (alpha - set_degree) / (1.0 - set_degree)
    on = x > 0
    safe = jnp.where(on, x, 1.0)
    return jnp.where(on, safe**exponent, 0.0)


def modulus(alpha, p):
    """Young's modulus of the concrete at ``alpha``, Pa, effective for creep:
    ``E_inf X(alpha) / (1 + phi)``, not below the fresh concrete's residual."""
    grown = p["modulus"] * growth(alpha, p["set_degree"], p["modulus_exponent"])
    fresh = FRESH_MODULUS_FRACTION * p["modulus"]
    return jnp.maximum(grown, fresh) / (1.0 + p["creep_coefficient"])


def tensile_strength(alpha, p):
    """``f_t,inf X(alpha)``, Pa (0 before set)."""
    return p["tensile_strength"] * growth(alpha, p["set_degree"], p["strength_exponent"])


def shrinkage(alpha, p):
    """Autogenous shrinkage strain (negative: the rest length shortens)."""
    return -p["autogenous_shrinkage"] * growth(alpha, p["set_degree"], 1.0)


def bond_area(spacing: float) -> float:
    """The area ``A`` that turns a bond force into a stress, m^2:
    ``d^2/(2 sqrt 2)``, the lattice's cell volume ``d^3/sqrt 2`` over twice the
    spacing. Under a uniaxial stress ``sigma`` along z each of a node's 8 bonds with
    a z component carries ``sigma A`` (from equilibrium of a z cut alone, whatever
    the stiffness ratio), so a bond breaks at ``N = f_t A`` when a uniaxial stress
    along the axis reaches ``f_t``. Under stress across the axis the in-plane bonds
    carry more or less than that, by the lattice's anisotropy."""
    return spacing**2 / (2.0 * math.sqrt(2.0))


DEFAULTS = {
    "modulus": 40e9,            # Pa, E at alpha = 1 (PHYSICS.md's X_inf)
    "modulus_exponent": 0.5,
    "tensile_strength": 4.0e6,  # Pa, f_t at alpha = 1
    "strength_exponent": 1.0,
    "set_degree": 0.2,          # alpha_0
    "expansion": 1.0e-5,        # 1/K, concrete
    "creep_coefficient": 0.5,   # phi of the effective modulus E/(1 + phi)
    "autogenous_shrinkage": 0.0,
    "soil_modulus": 50e6,       # Pa
    "soil_expansion": 1.0e-5,   # 1/K
    "interface_strength": 50e3,  # Pa, the shaft-soil bond's tensile strength
}

UNITS = {"modulus": "Pa", "modulus_exponent": "1", "tensile_strength": "Pa",
         "strength_exponent": "1", "set_degree": "1", "expansion": "1/K",
         "creep_coefficient": "1", "autogenous_shrinkage": "1", "soil_modulus": "Pa",
         "soil_expansion": "1/K", "interface_strength": "Pa"}


def check(p: dict) -> None:
    """Each law parameter within its physical range (an ``InputError`` naming the
    field, the value and the limit); tracers are let through."""
    values = {}
    for name, value in p.items():
        try:
            values[name] = float(np.asarray(value))
        except TypeError:  # a tracer (TracerArrayConversionError): nothing to check
            continue
    for name, value in values.items():
        if not math.isfinite(value):
            raise InputError(f"{name}={value!r} must be finite")
    rules = {
        "set_degree": lambda v: checks.in_range("set_degree", v, 0.0, 1.0,
                                                low_open=True, high_open=True),
        "expansion": lambda v: checks.non_negative("expansion", v, "1/K"),
        "soil_expansion": lambda v: checks.non_negative("soil_expansion", v, "1/K"),
        "modulus": lambda v: checks.positive("modulus", v, "Pa"),
        "soil_modulus": lambda v: checks.positive("soil_modulus", v, "Pa"),
        "creep_coefficient": lambda v: checks.non_negative("creep_coefficient", v),
        "autogenous_shrinkage": lambda v: checks.non_negative("autogenous_shrinkage", v),
        "interface_strength": lambda v: checks.non_negative("interface_strength", v,
                                                            "Pa"),
        "modulus_exponent": lambda v: checks.positive("modulus_exponent", v),
    }
    for name, rule in rules.items():
        if name in values:
            rule(values[name])
    for name in ("tensile_strength", "strength_exponent"):
        if name in values and values[name] <= 0:
            raise InputError(
                f"{name}={values[name]!r} gives a tensile strength "
                "f_t,inf ((alpha - alpha_0)/(1 - alpha_0))^n that is not positive "
                f"after set: {name} must be > 0")
