"""Validation of the curing-stress coupling (``dshaft.coupling``; issue 13).

``early_age_crack_time``: a bar of hardening concrete held along its axis (rollers
at both ends, free to contract sideways: the uniaxial restrained bar of early-age
cracking tests, e.g. RILEM TC 181's temperature-stress testing machine) whose
temperature and degree of hydration follow known histories, the same at every
node: heating to a peak, then cooling. Its stress is the restrained thermal
stress of an ageing material, ``sigma(t) = -int E(alpha(s)) alpha_T dT/ds ds`` from
set on, and it cracks when ``sigma`` meets the tensile strength ``f_t(alpha(t))``.
The reference integrates that by adaptive quadrature (scipy) and finds the
crossing by root finding: the model must crack within one output interval of it.
``early_age_stress_history``: the model's stress (the z bonds' tension over their
area) against the quadrature over the whole history before the crack.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.coupling import curing as cc
from dshaft.coupling import laws
from dshaft.thermal.geometry import build_grid
from dshaft.validation.case import Case, Producer, make_case

# The bar's histories and laws.
HISTORY = dict(rise=25.0, peak_h=20.0, alpha_u=0.75, tau_h=12.0, beta=1.0)
LAW = dict(laws.DEFAULTS, modulus=40e9, modulus_exponent=0.5, tensile_strength=4e6,
           strength_exponent=1.0, set_degree=0.2, expansion=1e-5, creep_coefficient=0.0,
           autogenous_shrinkage=0.0)


def temperature_rise(t_h):
    """T - T0, K: ``A (t/t_p) exp(1 - t/t_p)``, peak A at t_p."""
    x = np.asarray(t_h) / HISTORY["peak_h"]
    return HISTORY["rise"] * x * np.exp(1.0 - x)


def hydration(t_h):
    """alpha(t) = alpha_u exp(-(tau/t)^beta) (isothermal, for a known history)."""
    t = np.maximum(np.asarray(t_h, float), 1e-9)
    return HISTORY["alpha_u"] * np.exp(-((HISTORY["tau_h"] / t) ** HISTORY["beta"]))


def _growth(alpha, n):
    x = (alpha - LAW["set_degree"]) / (1.0 - LAW["set_degree"])
    return np.where(x > 0, np.maximum(x, 0.0) ** n, 0.0)


def reference_stress(t_h: float) -> float:
    """sigma(t), Pa, tension positive: the quadrature of the ageing restrained bar
    (independent of the model's code: the laws written out here)."""
    from scipy.integrate import quad

    def rate(s):  # (the set time below, where alpha reaches alpha_0)  # -E(alpha(s)) alpha_T dT/ds, per hour
        x = s / HISTORY["peak_h"]
        d_temp = HISTORY["rise"] / HISTORY["peak_h"] * (1.0 - x) * math.exp(1.0 - x)
        youngs = LAW["modulus"] * float(_growth(hydration(s), LAW["modulus_exponent"]))
        return -youngs * LAW["expansion"] * d_temp

    a = HISTORY["alpha_u"]
    t_set = HISTORY["tau_h"] / (-math.log(LAW["set_degree"] / a)) ** (1 / HISTORY["beta"])
    if t_h <= t_set:
        return 0.0
    return quad(rate, t_set, t_h, limit=200, epsabs=1e-3)[0]


def reference_crack_time() -> float:
    """The first t (h) with sigma(t) = f_t(alpha(t))."""
    from scipy.optimize import brentq

    def gap(t):
        return reference_stress(t) - LAW["tensile_strength"] * float(
            _growth(hydration(t), LAW["strength_exponent"]))

    grid = np.arange(HISTORY["peak_h"], 200.0, 1.0)
    values = [gap(t) for t in grid]
    k = next(i for i, v in enumerate(values) if v > 0)
    return brentq(gap, grid[k - 1], grid[k], xtol=1e-6)


def bar_config(cells=(2, 2, 6), spacing: float = 0.05, poisson: float = 0.2):
    """A quarter bar of concrete (mirror planes x = 0 and y = 0), ``cells`` grid
    cells per axis, rollers at both ends (axial displacement held)."""
    shape = tuple(2 * c + 1 for c in cells)
    grid = build_grid(spacing, (0.0, 0.0, 0.0), shape,
                      inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: np.zeros(len(p), bool),
                      mirror_low=(True, True, False))
    fields = cc.lattice(grid, np.ones(shape), lambda idx, pos: np.zeros(len(idx), int),
                        False, poisson, 0.3)
    z_index = np.unravel_index(fields["nodes"], shape)[2]
    frame = fields["frame"]
    mask = frame.mask.copy()
    mask[(z_index == 0) | (z_index == shape[2] - 1), 2] = 0.0
    fields["frame"] = dataclasses.replace(frame, mask=mask)
    middle = np.flatnonzero((z_index > 0) & (z_index < shape[2] - 1))
    return cc.CuringConfig(
        builder="restrained_bar", builder_args=(("cells", repr(cells)),), thermal=None,
        area=laws.bond_area(spacing), groups=(middle, middle, middle), section=middle,
        dims=(("spacing", spacing),), **fields)


def bar_history(interval_h: float, end_h: float, dtype=jnp.float64, law=None,
                histories=(None, None)):
    """(times h, stress Pa, first crack time h or None) of the model's bar; the
    stress is the mean tension of the bonds with a z component over their area."""
    config = bar_config()
    law = {k: jnp.asarray(v, dtype) for k, v in (law or LAW).items()}
    rise, degree = (f or g for f, g in zip(histories, (temperature_rise, hydration)))
    n = config.n_particles
    step = jax.jit(lambda c, t, a: cc.mechanics_step(config, law, c, t, a,
                                                     jnp.asarray(1e-12, dtype), 5000))
    carry = cc.initial_carry(config, law, jnp.full(n, float(rise(0.0)), dtype),
                             jnp.full(n, float(degree(0.0)), dtype), dtype)
    z_bonds = np.flatnonzero(np.abs(config.frame.unit[:, 2]) > 0.5)
    times, stress, crack = [0.0], [0.0], None
    for t in np.arange(interval_h, end_h + 1e-9, interval_h):
        temp = jnp.full(n, float(rise(t)), dtype)
        alpha = jnp.full(n, float(degree(t)), dtype)
        carry, obs = step(carry, temp, alpha)
        if crack is None and bool(np.any(np.asarray(obs["newly_broken"]))):
            crack = float(t)
            break
        times.append(float(t))
        stress.append(float(np.mean(np.asarray(carry.tension)[z_bonds] / (
            config.area * config.weight[z_bonds]))))
    return np.array(times), np.array(stress), crack


def elastic_factor() -> float:
    """The bar's own restrained stress over ``-E alpha_T dT`` for a step dT of a
    hardened bar (no ageing): 1 for an infinite lattice; the finite lattice's free
    faces carry their missing bonds' share (a per cent or so here)."""
    law = dict(LAW, modulus_exponent=1e-12)  # X = 1 once set
    _, stress, _ = bar_history(1.0, 1.0, law=law, histories=(
        lambda t: t, lambda t: 0.75))
    return float(stress[-1] / (-LAW["modulus"] * LAW["expansion"]))


def early_age_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    interval = 1.0 if fast else 0.25
    times, stress, crack = bar_history(interval, 120.0)
    eta = elastic_factor()
    t_ref = reference_crack_time()
    sample = times[(times > HISTORY["peak_h"] / 2) & (times < (crack or times[-1]))]
    sample = sample[:: max(1, len(sample) // 12)]
    ref = eta * np.array([reference_stress(t) for t in sample])
    model = np.interp(sample, times, stress)
    scale = LAW["tensile_strength"]
    worst = float(np.max(np.abs(model - ref)) / scale)
    return [
        make_case("early_age_crack_time", np.nan if crack is None else crack, t_ref, "h",
                  interval / t_ref,
                  note=f"restrained quarter bar, {interval:g} h intervals; the "
                       "analytic crossing of the ageing thermal stress and f_t(alpha) "
                       "(quadrature + brentq); pass: within one interval"),
        make_case("early_age_stress_history", worst, 0.0, "1", 5e-3 if fast else 5e-4,
                  rel_error=worst,
                  note=f"max |sigma_model - eta sigma_ref| / f_t,inf over "
                       f"{len(sample)} times before the crack (trapezoidal ageing per "
                       f"interval); eta = {eta:.4f}, the bar's own elastic factor "
                       "(one step of the hardened bar: its free faces)"),
    ]


PRODUCERS = [Producer(("early_age_crack_time", "early_age_stress_history"),
                      early_age_cases)]
