"""Gradient-based calibration of bond stiffnesses to wave speeds (replaces the seed's
trial-and-error search, 5.5.3.2).

Unknowns are ``theta = (log kn, log(ks/kn))`` (or ``log kn`` alone without an S
target): log space keeps both positive and makes the problem well conditioned,
because every lattice speed scales exactly as ``sqrt(stiffness/m)`` (the only time
scale of the lattice), so the first coordinate moves ``log c_p`` and ``log c_s`` by
the same amount and the second only their ratio. Residuals ``r = log(c/c_target)``
come from simulations (``wave_speed.measure_wave_speed``'s specimen and estimator);
their Jacobian ``J`` from ``jax.value_and_grad`` through the simulation, one
simulation (forward + reverse pass) per speed. Each iteration is ``optim.gn_step``:
the Levenberg-damped Gauss-Newton step ``-(J^T J + mu diag(J^T J))^-1 J^T r``
chained with ``optax.clip(optim.MAX_LOG_STEP)`` (a trust region in log space: at most
a factor e^2 per iteration); ``optimizer="adam"`` uses ``optax.adam`` on the loss
``1/2 |r|^2`` instead (slower, for comparison). ``calibration.batch`` runs the same
step for many targets in one compiled call.

Feasibility: ``ks/kn`` is kept in [``KS_RATIO_MIN``, ``KS_RATIO_MAX``]; a fit whose
ratio coordinate stays pinned at a bound with the error above ``tol`` cannot reach
the target c_s/c_p in that direction (PHYSICS.md 2: along [100] an FCC lattice
without rotations has c_s/c_p >= 1/sqrt 2, concrete needs about 0.61). It then
returns ``feasible=False``, the least-squares closest fit on the bound, and why.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from calibration import optim
from calibration import wave_speed as ws
from calibration.optim import KS_RATIO_MAX, KS_RATIO_MIN
from dshaft import checks
from dshaft._util import working_dtype
from dshaft.errors import InputError


@dataclasses.dataclass
class WaveSpeedFit:
    """Result of ``fit_wave_speeds`` (SI units: N/m, m/s, kg, m, s)."""

    kn: float
    ks: float
    cp: float
    cs: float | None
    target_cp: float
    target_cs: float | None
    iterations: int
    simulations: int
    history: list
    feasible: bool
    converged: bool
    reason: str
    spacing: float
    density: float
    mass: float
    orientation: str
    kind: str
    rotations: bool
    tol: float
    width: float
    seconds: float = 0.0
    packing: str = "fcc"
    contact: str = "bonded-linear"

    @property
    def rel_error_cp(self) -> float:
        return abs(self.cp / self.target_cp - 1.0)

    @property
    def rel_error_cs(self) -> float | None:
        if self.target_cs is None or self.cs is None:
            return None
        return abs(self.cs / self.target_cs - 1.0)

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["rel_error_cp"] = self.rel_error_cp
        out["rel_error_cs"] = self.rel_error_cs
        return out


def node_mass(density, spacing: float):
    """Mass of an FCC node, kg: ``rho d^3 / sqrt 2`` (one node per d^3/sqrt 2);
    ``density`` (kg/m^3) may be an array."""
    return density * spacing**3 / math.sqrt(2.0)


def log_speed_function(spec: ws.Specimen, every: int,
                       fixed_ks: float | None) -> Callable:
    """``log_speed(theta, mass, dt, t_end) -> log c`` (traceable) of the specimen
    with the stiffnesses of ``theta`` (``optim.stiffness_from_theta``); the dtype is
    ``dt``'s."""
    speed = ws.speed_function(spec, every)

    def log_speed(theta, mass, dt, t_end):
        kn, ks = optim.stiffness_from_theta(theta, fixed_ks)
        params = ws.specimen_params({"mass": mass, "kn": kn, "ks": ks}, dt.dtype)
        return jnp.log(speed(params, dt, t_end))

    return log_speed


@functools.lru_cache(maxsize=64)
def log_speed_and_grad(spec: ws.Specimen, every: int, fixed_ks: float | None):
    """Jitted ``(theta, mass, dt, t_end) -> (log c, d log c / d theta)``."""
    return jax.jit(jax.value_and_grad(log_speed_function(spec, every, fixed_ks)))


def _measure(spec, theta, mass, fixed_ks, c_nom, dtype, every_floor):
    """(log c, gradient, simulations, c) with the window re-placed when needed.

    ``every_floor`` (a dict) keeps the steps per sample from shrinking during a fit,
    so that the compiled simulation is reused instead of recompiled.
    """
    kn, ks = (float(x) for x in optim.stiffness_from_theta(theta, fixed_ks))
    dt_max = float(ws.stable_dt(spec, mass, kn, ks if spec.scene.config.shear else 0.0))
    sims = 0
    for _ in range(3):
        t_end = 4.0 * spec.width / c_nom
        every = max(ws.steps_per_sample(spec, t_end, dt_max), every_floor.get(spec, 0))
        every_floor[spec] = every
        dt = t_end / (ws.N_SAMPLES * every)
        fn = log_speed_and_grad(spec, every, fixed_ks)
        value, grad = fn(theta, jnp.asarray(mass, dtype), jnp.asarray(dt, dtype),
                         jnp.asarray(t_end, dtype))
        sims += 1
        c = math.exp(float(value))
        if 0.8 <= c / c_nom <= 1.3:
            break
        c_nom = c
    return float(value), np.asarray(grad, float), sims, c


def check_fit_inputs(target_cp: float, target_cs: float | None, spacing: float,
                     density: float, orientation: str, kind: str, tol: float) -> None:
    """Raise ``InputError`` naming the first bad argument of a stiffness fit."""
    checks.positive("target_cp", target_cp, "m/s")
    if target_cs is not None:
        checks.positive("target_cs", target_cs, "m/s")
    checks.positive("spacing", spacing, "m")
    checks.positive("density", density, "kg/m^3")
    checks.choice("orientation", orientation, list(ws.ORIENTATIONS))
    checks.choice("kind", kind, list(ws.KINDS))
    checks.positive("tol", tol)
    if kind == "bar" and target_cs is not None:
        raise InputError("kind='bar' fits the bar speed only: give target_cp (the bar "
                         "speed, e.g. targets.bar) and target_cs=None")


def fit_wave_speeds(target_cp: float, target_cs: float | None = None,
                    spacing: float = 0.05, density: float = 2400.0,
                    orientation: str = "111", kind: str = "bulk",
                    rotations: bool = True, tol: float = optim.TOL, ks: float = 0.0,
                    max_iterations: int = 30, optimizer="gauss-newton",
                    width: float = ws.DEFAULT_WIDTH, progress: bool = False,
                    kn0: float | None = None, ks0: float | None = None,
                    dtype=None) -> WaveSpeedFit:
    """Fit kn (and ks when ``target_cs`` is given) so that the simulated lattice
    speeds along z of ``orientation`` match the targets (m/s) within ``tol``.

    ``kind="bulk"``: c_p and c_s of a laterally periodic specimen; ``kind="bar"``:
    the bar speed (give it as ``target_cp``). Without ``target_cs`` the shear
    stiffness is held at ``ks`` (0: a central-spring lattice). ``rotations``: the
    particles' rotational degrees of freedom (they change c_s). The starting point
    is dimensional, ``kn0 = m (c_p/d)^2``, ``ks0 = m (c_s/d)^2``, with the node mass
    ``m = rho d^3/sqrt 2``. ``dtype``: "float32"/"float64" (default: float64 when
    jax_enable_x64 is on). See the module docstring for the method.
    """
    check_fit_inputs(target_cp, target_cs, spacing, density, orientation, kind, tol)
    start = time.perf_counter()
    dtype = working_dtype(dtype)
    mass = node_mass(float(density), spacing)
    fit_ks = target_cs is not None
    fixed_ks = None if fit_ks else float(ks)
    shear = fit_ks or float(ks) > 0
    rot = bool(rotations) and shear
    modes = ["p", "s"] if fit_ks else ["p"]
    specs = [ws.build_specimen(float(spacing), orientation, kind, m, shear, rot, width)
             for m in modes]
    kn_start = mass * (target_cp / spacing) ** 2 if kn0 is None else float(kn0)
    ks_start = None
    if fit_ks:
        ks_start = mass * (target_cs / spacing) ** 2 if ks0 is None else float(ks0)
    theta = jnp.asarray(optim.stiffness_theta(kn_start, ks_start), dtype)
    targets = np.log([target_cp] + ([target_cs] if fit_ks else []))
    bounds = optim.stiffness_bounds(fit_ks)
    opt = optim.make_optimizer(optimizer)
    opt_state = opt.init(theta)
    kn_init, ks_init = (float(x) for x in optim.stiffness_from_theta(theta, fixed_ks))
    c_nom = [ws.nominal_speed(spec, mass, kn_init, ks_init if shear else 0.0)
             for spec in specs]
    history, sims, pinned, best, floors = [], 0, 0, None, {}
    feasible, converged, reason = True, False, ""
    bar = optim.progress_bar(progress, max_iterations)
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        # Measure every speed and its gradient in theta (window re-placed if needed).
        values, rows = [], []
        for k, spec in enumerate(specs):
            value, grad, n_sim, c_nom[k] = _measure(spec, theta, mass, fixed_ks,
                                                    c_nom[k], dtype, floors)
            sims += n_sim
            values.append(value)
            rows.append(grad)
        residual = np.array(values) - targets
        rel = np.asarray(optim.relative_error(jnp.asarray(residual, dtype)))
        record = history_record(iteration, theta, fixed_ks, np.exp(values), residual,
                                rel)
        history.append(record)
        if best is None or record["loss"] < best["loss"]:
            best = record
        if bar is not None:
            bar.update(1)
            bar.set_postfix(err=f"{rel.max():.2e}")
        if rel.max() <= tol:
            converged = True
            break
        # One step; a ratio pinned at its bound twice without progress: infeasible.
        step = optim.gn_step(opt, opt_state, theta, jnp.asarray(np.array(rows), dtype),
                             jnp.asarray(residual, dtype), bounds)
        side = int(step.pinned[1]) if fit_ks else 0
        pinned = pinned + 1 if side else 0
        if pinned >= 2 and (history[-2]["loss"] - record["loss"]
                            <= 1e-3 * history[-2]["loss"]):
            feasible = False
            reason = _infeasible_reason(orientation, rot, np.exp(values), target_cp,
                                        target_cs, side < 0)
            break
        theta, opt_state = step.theta, step.opt_state
    if bar is not None:
        bar.close()
    final = history[-1] if (converged or not feasible) else best
    if not converged and feasible:
        reason = (f"not converged in {max_iterations} iterations (max relative error "
                  f"{final['max_rel_error']:.3g} > tol {tol:g})")
    return WaveSpeedFit(
        kn=final["kn"], ks=float(final["ks"]), cp=final["cp"], cs=final["cs"],
        target_cp=float(target_cp), target_cs=None if target_cs is None else
        float(target_cs), iterations=iteration, simulations=sims, history=history,
        feasible=feasible, converged=converged, reason=reason, spacing=float(spacing),
        density=float(density), mass=mass, orientation=orientation, kind=kind,
        rotations=rot, tol=float(tol), width=float(width),
        seconds=time.perf_counter() - start)


def history_record(iteration: int, theta, fixed_ks: float | None, speeds, residual,
                   rel) -> dict:
    """One entry of a fit's history: the iterate's kn, ks (N/m), speeds cp, cs
    (m/s), loss ``1/2 |r|^2`` and largest relative error ``rel``."""
    kn, ks = optim.stiffness_from_theta(theta, fixed_ks)
    return {"iteration": iteration, "kn": float(kn), "ks": float(ks),
            "cp": float(speeds[0]),
            "cs": float(speeds[1]) if len(speeds) > 1 else None,
            "loss": 0.5 * float(residual @ residual), "max_rel_error": float(rel.max())}


def _infeasible_reason(orientation, rotations, speeds, target_cp, target_cs, at_low):
    ratio = speeds[1] / speeds[0]
    bound = KS_RATIO_MIN if at_low else KS_RATIO_MAX
    side = "above" if at_low else "below"
    return (f"along [{orientation}] ({'with' if rotations else 'without'} rotations) "
            f"the lattice keeps c_s/c_p {side} about {ratio:.4f} (reached at ks/kn = "
            f"{bound:g}); the target ratio {target_cs / target_cp:.4f} is out of reach. "
            "Returned the least-squares closest fit on that bound"
            + ("; use another orientation (e.g. '111')" if orientation != "111" else
               "; no ks >= 0 reaches it in this direction"))
