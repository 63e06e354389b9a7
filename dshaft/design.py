"""Design against curing cracks: the cracking index as a differentiable function of
the mix and the temperatures, and ``placement``, the search practice answers with
the 20 C rule and tables.

``design_function(scene, ...)`` returns ``fn(values) -> Design`` for a
``dshaft.scenes.curing_shaft`` scene: ``values`` maps design variables to
numbers, any of

- the mix: ``binder`` (kg/m^3), ``w_cm``, ``fly_ash``, ``slag`` (fractions of the
  binder): the hydration parameters follow through the Schindler & Folliard
  regressions written in jax.numpy (``hydration.regressions(..., xp=jnp)``), and
  the water and aggregate masses through the mix's volume (``Mix.masses``);
- ``placement_temperature`` and ``soil_temperature`` (degC): the initial field
  ``phi T_p + (1 - phi) T_s`` (and the soil's held far field);
- any law parameter (``dshaft.coupling.laws.DEFAULTS``) or thermal parameter of
  the scene;

and ``Design`` holds the peak cracking index over the concrete and time and the
largest centre-to-surface difference, both differentiable (``jax.grad`` through
the heat network's steps and the quasi-static solves; the index's maximum is
differentiable where it is attained at one node and time, and only before any
bond breaks: breakage is a switch).

``placement(scene, variable, ...)``: the largest placement temperature (or
binder content; or the smallest fly-ash fraction, ``increasing=False``) that keeps
the peak cracking index at most ``limit / margin``: safeguarded Newton on the
index's value and gradient, with the 20 C rule's answer for the same variable
beside it (the value at which the centre-to-surface difference reaches 20 C).
"""

from __future__ import annotations

import dataclasses
import types
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.coupling.curing import CuringConfig
from dshaft.coupling.run import curing_history
from dshaft.errors import InputError
from dshaft.thermal.hydration import Mix, regressions
from dshaft.thermal.run import LIMIT_DIFFERENCE_C

MIX_FIELDS = ("binder", "w_cm", "fly_ash", "slag")
TEMPERATURES = ("placement_temperature", "soil_temperature")


class Design(NamedTuple):
    peak_index: Any  # () the largest cracking index over concrete nodes and time
    max_difference: Any  # () C, the largest centre-to-surface difference
    broken: Any  # () number of bonds broken (gradients are meaningful at 0)


def mix_params(mix: Mix, values: dict) -> dict:
    """The thermal params a mix sets, with ``values`` (traced or not) for some of
    ``MIX_FIELDS``: H_u, alpha_u, tau, beta, E, binder, water_mass,
    aggregate_mass. Regression overrides given in the ``Mix`` itself are kept."""
    fields = dataclasses.asdict(mix)
    fields.update({k: v for k, v in values.items() if k in MIX_FIELDS})
    ns = types.SimpleNamespace(**fields)
    derived = regressions(ns, xp=jnp)
    out = {k: (getattr(mix, k) if getattr(mix, k) is not None else v)
           for k, v in derived.items()}
    water = ns.w_cm * ns.binder
    out.update(binder=ns.binder, water_mass=water,
               aggregate_mass=mix.density - ns.binder - water)
    return out


def design_function(scene, duration: float, sample_every: float = 7200.0,
                    dt: float | None = None, dtype=None):
    """``fn(values) -> Design`` for a curing scene over ``duration`` s (see the
    module docstring); ``dt``: the heat step (default 0.95 x the stability limit
    at the scene's params, fitted to ``sample_every``)."""
    if not isinstance(scene.config, CuringConfig):
        raise InputError("design_function needs a dshaft.scenes.curing_shaft scene")
    checks.positive("duration", duration, "s")
    n = max(1, int(round(duration / sample_every)))
    history = curing_history(scene, n, sample_every, dt, dtype)
    mix = scene.config.mix or Mix()
    base = dict(zip(TEMPERATURES, scene.config.temperatures))
    phi = np.asarray(scene.config.thermal.concrete)
    concrete = np.asarray(scene.config.concrete)

    def fn(values: dict) -> Design:
        unknown = [k for k in values if k not in MIX_FIELDS + TEMPERATURES
                   and k not in scene.params]
        if unknown:
            raise InputError(f"unknown design variable {unknown[0]!r}: use one of "
                             f"{', '.join(MIX_FIELDS + TEMPERATURES)}, or a param "
                             "of the scene")
        params = dict(scene.params)
        if any(k in MIX_FIELDS for k in values):
            params.update(mix_params(mix, values))
        params.update({k: v for k, v in values.items() if k in scene.params})
        temps = {**base, **{k: v for k, v in values.items() if k in TEMPERATURES}}
        temperature = (phi * temps["placement_temperature"]
                       + (1.0 - phi) * temps["soil_temperature"])
        state = scene.state._replace(temperature=temperature)
        index, broken, difference = history(params, state)
        peak = jnp.max(jnp.where(concrete, index, -jnp.inf))
        return Design(peak, jnp.max(difference), jnp.sum(broken))

    return fn


@dataclasses.dataclass
class Placement:
    """``placement``'s answer: ``value`` of ``variable`` at which the peak index is
    ``target`` (= limit / margin), the 20 C rule's value beside it, and each
    evaluation (value, index, d index / d value, max difference)."""

    variable: str
    value: float
    target: float
    rule_20C_value: float | None
    evaluations: list
    converged: bool

    def summary(self) -> dict:
        return {"variable": self.variable, "value": self.value,
                "target_index": self.target, "rule_20C_value": self.rule_20C_value,
                "evaluations": len(self.evaluations), "converged": self.converged}


def placement(scene, variable: str = "placement_temperature", limit: float = 1.0,
              margin: float = 1.25, bounds=None, duration: float = 5 * 86400.0,
              sample_every: float = 7200.0, tol: float = 0.01,
              max_evaluations: int = 12, dtype=None) -> Placement:
    """The ``variable`` (``placement_temperature``, ``binder``, ``fly_ash``, or
    another design variable) at which the peak cracking index reaches
    ``limit / margin`` (see the module docstring); ``bounds`` (low, high) bracket
    the search (defaults per variable), ``tol`` the index's tolerance."""
    checks.positive("limit", limit)
    checks.at_least("margin", margin, 1.0)
    defaults = {"placement_temperature": (5.0, 40.0), "binder": (250.0, 550.0),
                "fly_ash": (0.0, 0.5), "slag": (0.0, 0.7), "w_cm": (0.3, 0.6)}
    if bounds is None:
        if variable not in defaults:
            raise InputError(f"give bounds=(low, high) for {variable!r}")
        bounds = defaults[variable]
    low, high = (float(b) for b in bounds)
    if not low < high:
        raise InputError(f"bounds={bounds!r} must be (low, high) with low < high")
    target = limit / margin
    fn = design_function(scene, duration, sample_every, dtype=dtype)

    def index_of(x):
        return fn({variable: x}).peak_index

    value_and_grad = jax.jit(jax.value_and_grad(index_of))
    difference = jax.jit(lambda x: fn({variable: x}).max_difference)
    evaluations = []

    def evaluate(x):
        v, g = value_and_grad(jnp.asarray(x))
        evaluations.append((float(x), float(v), float(g), float(difference(x))))
        return float(v) - target, float(g)

    x, converged = _safeguarded_newton(evaluate, low, high, tol)
    rule = _rule_value(difference, low, high, evaluations)
    return Placement(variable, x, target, rule, evaluations, converged)


def _safeguarded_newton(evaluate, low, high, tol, max_evaluations=12):
    """A root of ``g`` in [low, high] from ``evaluate(x) -> (g, g')``: Newton steps
    kept inside the bracket, bisection otherwise. A sign that does not change over
    the bracket returns the bound where g <= 0 is closest (unconverged)."""
    g_low, d_low = evaluate(low)
    g_high, d_high = evaluate(high)
    if g_low * g_high > 0:
        return (high if g_high <= 0 else low), False
    x, g, d = (low, g_low, d_low) if abs(g_low) < abs(g_high) else (high, g_high, d_high)
    for _ in range(max_evaluations - 2):
        step = x - g / d if d else None
        x = step if step is not None and low < step < high else 0.5 * (low + high)
        g, d = evaluate(x)
        if abs(g) <= tol:
            return x, True
        if (g < 0) == (g_low < 0):
            low, g_low = x, g
        else:
            high, g_high = x, g
    return x, False


def _rule_value(difference, low, high, evaluations) -> float | None:
    """The variable's value at which the max centre-to-surface difference is 20 C
    (bisection on the thermal model; None when the rule holds or fails over the
    whole bracket)."""
    d_low, d_high = float(difference(low)), float(difference(high))
    limit = LIMIT_DIFFERENCE_C
    if (d_low - limit) * (d_high - limit) > 0:
        return None
    for _ in range(20):
        mid = 0.5 * (low + high)
        d = float(difference(mid))
        if (d - limit) * (d_low - limit) > 0:
            low, d_low = mid, d
        else:
            high = mid
        if high - low < 1e-3 * max(1.0, abs(mid)):
            break
    return 0.5 * (low + high)


__all__ = ["Design", "Placement", "design_function", "mix_params", "placement"]
