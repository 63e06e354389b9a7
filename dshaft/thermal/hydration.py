"""Cement hydration: heat release, degree of hydration and curing-dependent properties.

Schindler & Folliard (2005), "Heat of hydration models for cementitious materials",
ACI Materials Journal 102(1), 24-33, with the activation energy of Schindler (2004),
ACI Mater. J. 101(1); van Breugel (1997) for the specific heat. PHYSICS.md section 3.

- Equivalent age (Arrhenius), per time step ``dt`` (s):
  ``d t_e = exp((E/R) (1/T_r - 1/T)) dt``, T and T_r in kelvin, ``R = 8.314 J/(mol K)``.
- Degree of hydration ``alpha(t_e) = alpha_u exp(-(tau/t_e)^beta)``, computed as
  ``alpha_u exp(-exp(beta (ln tau - ln t_e)))`` so that t_e -> 0 is finite (alpha = 0).
- Heat released per unit volume over a step: ``H_u C_c (alpha_new - alpha_old)``
  (J/m^3).
- ``k(alpha) = k_u (1.33 - 0.33 alpha)`` (Schindler 2002);
  ``rho c = W_c alpha c_ef + W_c (1 - alpha) c_c + W_a c_a + W_w c_w`` with
  ``c_ef = 8.4 T[degC] + 339`` J/(kg K) (van Breugel 1997), in J/(m^3 K).
"""

from __future__ import annotations

import dataclasses
import functools

import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.errors import InputError

GAS_CONSTANT = 8.314  # J/(mol K)
KELVIN = 273.15


def _strict_keywords(cls):
    """Unknown keyword arguments raise InputError with the closest valid name."""
    init = cls.__init__
    names = [f.name for f in dataclasses.fields(cls)]

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        checks.unknown_keys(cls.__name__, kwargs, names)
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls


@_strict_keywords
@dataclasses.dataclass(frozen=True)
class Mix:
    """A concrete mix and the hydration parameters derived from it.

    binder: cementitious content C_c, kg/m^3. w_cm: water / cementitious ratio
    (0.2-0.8).
    fly_ash, slag: mass fractions of the binder; fly_ash_cao: CaO fraction of the ash.
    c3s, c2s, c3a, c4af, so3, free_cao, mgo: Bogue mass fractions of the cement
    (must sum to <= 1). blaine: fineness, m^2/kg. density: kg/m^3.
    k_u: ultimate (hardened) conductivity, W/(m K). c_cement, c_aggregate, c_water:
    specific heats, J/(kg K). heat_capacity: a constant rho c (J/(m^3 K)) instead of
    van Breugel's c(alpha, T) (None = van Breugel). reference_temperature: T_r, degC.
    H_u (J/kg), alpha_u, tau (s), beta, E (J/mol): direct overrides of the regressions.
    """

    binder: float = 400.0
    w_cm: float = 0.42
    fly_ash: float = 0.0
    slag: float = 0.0
    fly_ash_cao: float = 0.1
    c3s: float = 0.55
    c2s: float = 0.18
    c3a: float = 0.08
    c4af: float = 0.10
    so3: float = 0.03
    free_cao: float = 0.01
    mgo: float = 0.02
    blaine: float = 380.0
    density: float = 2400.0
    k_u: float = 2.1
    c_cement: float = 1140.0
    c_aggregate: float = 800.0
    c_water: float = 4184.0
    heat_capacity: float | None = None
    reference_temperature: float = 21.0
    H_u: float | None = None
    alpha_u: float | None = None
    tau: float | None = None
    beta: float | None = None
    E: float | None = None

    def __post_init__(self):
        checks.positive("Mix.binder", self.binder, "kg/m^3")
        checks.in_range("Mix.w_cm", self.w_cm, 0.2, 0.8)
        for name in ("fly_ash", "slag", "fly_ash_cao", "c3s", "c2s", "c3a", "c4af",
                     "so3", "free_cao", "mgo"):
            checks.in_range(f"Mix.{name}", getattr(self, name), 0.0, 1.0)
        if self.fly_ash + self.slag > 1.0:
            raise InputError(
                f"Mix.fly_ash + Mix.slag = {self.fly_ash + self.slag:.4g} must be <= 1 "
                "(fractions of the binder)")
        bogue = sum(getattr(self, n) for n in BOGUE)
        if bogue > 1.0 + 1e-9:
            raise InputError(
                "Mix cement composition c3s+c2s+c3a+c4af+so3+free_cao+mgo = "
                f"{bogue:.4g} "
                "must not exceed 1 (mass fractions)")
        for name in ("c3s", "c3a", "so3"):
            checks.positive(f"Mix.{name}", getattr(self, name))
        for name in ("blaine", "density", "k_u", "c_cement", "c_aggregate", "c_water"):
            checks.positive(f"Mix.{name}", getattr(self, name))
        water = self.w_cm * self.binder
        if self.binder + water >= self.density:
            raise InputError(
                f"Mix: binder + water = {self.binder + water:.4g} kg/m^3 must be below "
                f"density={self.density} (no room for aggregate)")
        for name in ("heat_capacity", "H_u", "tau", "beta", "E"):
            if getattr(self, name) is not None:
                checks.positive(f"Mix.{name}", getattr(self, name))
        if self.alpha_u is not None:
            checks.in_range("Mix.alpha_u", self.alpha_u, 0.0, 1.0, low_open=True)

    def parameters(self) -> dict:
        """{H_u J/kg, alpha_u, tau s, beta, E J/mol}: overrides, else the
        regressions."""
        derived = regressions(self)
        return {k: float(getattr(self, k)) if getattr(self, k) is not None else v
                for k, v in derived.items()}

    def masses(self) -> dict:
        """{cement, water, aggregate} kg/m^3 for van Breugel's heat capacity."""
        water = self.w_cm * self.binder
        return {"cement": self.binder, "water": water,
                "aggregate": self.density - self.binder - water}


BOGUE = ("c3s", "c2s", "c3a", "c4af", "so3", "free_cao", "mgo")


def cement_heat(mix) -> float:
    """H_cem, J/kg: 500 C3S + 260 C2S + 866 C3A + 420 C4AF + 624 SO3 + 1186 FreeCaO
    + 850 MgO (J/g; Schindler & Folliard 2005, eq. 2). ``mix``: a ``Mix`` or any
    object with its fields (``MixFields``)."""
    j_per_g = (500 * mix.c3s + 260 * mix.c2s + 866 * mix.c3a + 420 * mix.c4af
               + 624 * mix.so3 + 1186 * mix.free_cao + 850 * mix.mgo)
    return 1000.0 * j_per_g


def regressions(mix, xp=np) -> dict:
    """H_u, alpha_u, tau (s), beta, E from the mix (Schindler & Folliard 2005 eqs. 2-7;
    E from Schindler 2004: ``22100 f_E C3A^0.30 C4AF^0.25 Blaine^0.35``). ``xp``:
    numpy (floats, float64 whatever JAX's precision) or jax.numpy (traced mix
    fields, for gradients with respect to the mix: ``dshaft.design``)."""
    p_cem = 1.0 - mix.fly_ash - mix.slag
    h_u = (cement_heat(mix) * p_cem + 461e3 * mix.slag
           + 1800e3 * mix.fly_ash_cao * mix.fly_ash)
    alpha_u = xp.minimum(1.0, 1.031 * mix.w_cm / (0.194 + mix.w_cm)
                         + 0.5 * mix.fly_ash + 0.3 * mix.slag)
    tau_h = (66.78 * mix.c3a ** -0.154 * mix.c3s ** -0.401 * mix.blaine ** -0.804
             * mix.so3 ** -0.758 * xp.exp(2.187 * mix.slag
                                          + 9.5 * mix.fly_ash * mix.fly_ash_cao))
    beta = (181.4 * mix.c3a ** 0.146 * mix.c3s ** 0.227 * mix.blaine ** -0.535
            * mix.so3 ** 0.558 * xp.exp(-0.647 * mix.slag))
    f_e = 1.0 - 1.05 * mix.fly_ash * (1.0 - mix.fly_ash_cao / 0.40) + 0.40 * mix.slag
    energy = 22100.0 * f_e * mix.c3a ** 0.30 * mix.c4af ** 0.25 * mix.blaine ** 0.35
    out = {"H_u": h_u, "alpha_u": alpha_u, "tau": tau_h * 3600.0, "beta": beta,
           "E": energy}
    return {k: float(v) for k, v in out.items()} if xp is np else out


def age_rate(temperature_c, activation_energy, reference_c):
    """d t_e / dt = exp((E/R)(1/T_r - 1/T)), T in degC converted to kelvin."""
    t_k = temperature_c + KELVIN
    return jnp.exp(activation_energy / GAS_CONSTANT
                   * (1.0 / (reference_c + KELVIN) - 1.0 / t_k))


def degree_of_hydration(equivalent_age, alpha_u, tau, beta):
    """alpha = alpha_u exp(-(tau/t_e)^beta) in log space; 0 at t_e = 0 with finite
    gradients (double-where)."""
    positive = equivalent_age > 0
    safe = jnp.where(positive, equivalent_age, 1.0)
    power = jnp.exp(beta * (jnp.log(tau) - jnp.log(safe)))
    return jnp.where(positive, alpha_u * jnp.exp(-power), 0.0)


def conductivity_factor(alpha):
    """k(alpha)/k_u = 1.33 - 0.33 alpha (Schindler 2002)."""
    return 1.33 - 0.33 * alpha


def van_breugel_rho_c(alpha, temperature_c, masses: dict, c_cement, c_aggregate,
                      c_water):
    """rho c, J/(m^3 K): W_c alpha c_ef + W_c (1-alpha) c_c + W_a c_a + W_w c_w."""
    c_ef = 8.4 * temperature_c + 339.0
    w_c = masses["cement"]
    return (w_c * alpha * c_ef + w_c * (1.0 - alpha) * c_cement
            + masses["aggregate"] * c_aggregate + masses["water"] * c_water)


@_strict_keywords
@dataclasses.dataclass(frozen=True)
class Soil:
    """The ground around a shaft.

    conductivity: k, W/(m K). heat_capacity: rho c, J/(m^3 K). temperature: initial
    and far-field temperature, degC. extent: how far the soil reaches beyond the
    shaft's surface, m. depth_below_toe: soil modelled below the toe, m.
    """

    conductivity: float = 1.5
    heat_capacity: float = 2.0e6
    temperature: float = 20.0
    extent: float = 2.0
    depth_below_toe: float = 2.0

    def __post_init__(self):
        checks.positive("Soil.conductivity", self.conductivity, "W/(m K)")
        checks.positive("Soil.heat_capacity", self.heat_capacity, "J/(m^3 K)")
        checks.in_range("Soil.temperature", self.temperature, -60.0, 100.0)
        checks.positive("Soil.extent", self.extent, "m")
        checks.positive("Soil.depth_below_toe", self.depth_below_toe, "m")


def from_table(cls_name: str, table: dict, where: str = "table"):
    """A ``Mix`` or ``Soil`` from a TOML table; unknown keys raise ``InputError``
    with the closest valid key."""
    classes = {"Mix": Mix, "Soil": Soil}
    checks.choice(f"{where}: class", cls_name, list(classes))
    cls = classes[cls_name]
    if not isinstance(table, dict):
        raise InputError(f"{where} must be a table of {cls_name} fields")
    names = [f.name for f in dataclasses.fields(cls)]
    checks.unknown_keys(where, table, names)
    return cls(**table)
