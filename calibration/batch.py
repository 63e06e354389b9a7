"""Calibrating many materials at once: ``fit_wave_speeds_batch``.

The stiffness fit of ``calibration.fit`` for a table of targets (concretes, soils)
as one compiled call: ``jit(vmap(member))``, where ``member`` is a ``lax.scan`` over a
fixed number of iterations of the same step as the single fit (``optim.gn_step``:
the same bounds on ``ks/kn``, the same trust region ``optim.MAX_LOG_STEP`` and the
same tolerance test ``optim.converged``). A target that meets ``tol`` stops moving
(its later iterations repeat the converged iterate), so that every member runs the
same static program.

What differs from the single fit is only what a compiled loop cannot do on the
host: the record window follows the last measured speed without a re-run, the
time step is traced, ``min(t_end/n, SAFETY h_crit)``, with the static step count
``n`` sized on the host with a 1.5x margin (``wave_speed.stable_dt`` bounds
``h_crit`` on traced stiffnesses), and feasibility is judged after the run (the
best iterate on a ratio bound with its error above ``tol``).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from calibration import optim
from calibration import wave_speed as ws
from calibration.fit import (
    WaveSpeedFit,
    check_fit_inputs,
    history_record,
    log_speed_function,
    node_mass,
)
from dshaft._util import working_dtype
from dshaft.errors import InputError


@dataclasses.dataclass
class BatchFit:
    """Result of ``fit_wave_speeds_batch``: one ``WaveSpeedFit`` per target and the
    cost of the single compiled, vmapped call (``seconds`` includes compilation,
    ``seconds_run`` is a second call of the compiled function)."""

    fits: list
    seconds: float
    seconds_run: float
    simulations: int
    throughput: float  # calibrated targets per second (compiled run)
    simulations_per_second: float


def _traced_log_speed(spec: ws.Specimen, every: int):
    """``(theta, mass, c_nom) -> log c`` with the window at ``c_nom`` and a traced,
    stable time step (no gradient through the step size)."""
    log_speed = log_speed_function(spec, every, None)

    def fn(theta, mass, c_nom):
        kn, ks = optim.stiffness_from_theta(theta)
        t_end = 4.0 * spec.width / c_nom
        dt = jnp.minimum(t_end / (ws.N_SAMPLES * every),
                         ws.stable_dt(spec, mass, kn, ks))
        return log_speed(theta, mass, jax.lax.stop_gradient(dt), t_end)

    return jax.value_and_grad(fn)


def _batch_program(specs, every, iterations: int, tol: float, max_log_step: float):
    """jit(vmap(member)): ``iterations`` steps of ``optim.gn_step`` per target."""
    measures = [_traced_log_speed(spec, n) for spec, n in zip(specs, every)]
    optimizer = optim.make_optimizer("gauss-newton", max_log_step)
    bounds = optim.stiffness_bounds(True)

    def member(theta, log_target, mass, c_nom):
        def body(carry, _):
            theta, opt_state, c_nom = carry
            values, grads = zip(*(m(theta, mass, c_nom[k])
                                  for k, m in enumerate(measures)))
            residual = jnp.stack(values) - log_target
            step = optim.gn_step(optimizer, opt_state, theta, jnp.stack(grads),
                                 residual, bounds)
            done = optim.converged(residual, tol)
            keep = jax.tree_util.tree_map(
                lambda old, new: jnp.where(done, old, new), (theta, opt_state),
                (step.theta, step.opt_state))
            speeds = jnp.exp(jnp.stack(values))
            return (*keep, speeds), (theta, speeds)

        carry = (theta, optimizer.init(theta), c_nom)
        _, (thetas, speeds) = jax.lax.scan(body, carry, None, length=iterations)
        return thetas, speeds

    return jax.jit(jax.vmap(member))


def _steps_per_sample(specs, mass, kn0, ks0, c_nom) -> list[int]:
    """Static steps per sample of each specimen, for every target's start
    (stiffnesses ``kn0``, ``ks0``) with a 1.5x margin (they move during the fit)."""
    every = []
    for k, spec in enumerate(specs):
        dt_max = ws.stable_dt(spec, mass, kn0, ks0)
        t_end = 4.0 * spec.width / c_nom[:, k]
        most = max(ws.steps_per_sample(spec, float(t), float(h))
                   for t, h in zip(t_end, dt_max))
        every.append(math.ceil(1.5 * most))
    return every


def _member_fit(thetas, speeds, target_cp, target_cs, tol, iterations, **fields):
    """The ``WaveSpeedFit`` of one target from its iterates: the first within
    ``tol`` (later ones repeat it), or the best when none is."""
    residual = np.log(np.asarray(speeds, float) / np.array([target_cp, target_cs]))
    err = np.asarray(optim.relative_error(residual)).max(axis=1)
    # The first iterate within tol, as the single fit reports it; else the best.
    within = np.nonzero(err <= tol)[0]
    best = int(within[0]) if within.size else int(np.argmin(err))
    history = [history_record(i + 1, np.asarray(thetas[i], float), None, speeds[i],
                              residual[i], err[i]) for i in range(iterations)]
    bounds = optim.stiffness_bounds(True)
    at_bound = bool(optim.bound_side(jnp.asarray(thetas[best]), bounds)[1] != 0)
    feasible = not (at_bound and err[best] > tol)
    ratio = history[best]["ks"] / history[best]["kn"]
    if err[best] <= tol:
        reason = ""
    elif not feasible:
        reason = "ks/kn pinned at a bound: c_s/c_p out of reach"
    elif ratio < 1e-2 or ratio > 10.0:
        reason = (f"not converged in {iterations} iterations; ks/kn = {ratio:.3g} is "
                  "heading for a bound: the target c_s/c_p is probably out of reach "
                  "(run fit_wave_speeds for a definite answer)")
    else:
        reason = f"not converged in {iterations} iterations"
    h = history[best]
    return WaveSpeedFit(
        kn=h["kn"], ks=h["ks"], cp=h["cp"], cs=h["cs"], target_cp=float(target_cp),
        target_cs=float(target_cs), iterations=best + 1, history=history,
        feasible=feasible, converged=bool(err[best] <= tol), reason=reason,
        tol=float(tol), **fields)


def fit_wave_speeds_batch(target_cp, target_cs, density, spacing: float = 0.05,
                          orientation: str = "111", kind: str = "bulk",
                          rotations: bool = True, iterations: int = 6,
                          tol: float = optim.TOL, width: float = ws.DEFAULT_WIDTH,
                          max_log_step: float = optim.MAX_LOG_STEP,
                          dtype=None) -> BatchFit:
    """Calibrate (kn, ks) for many materials at once: arrays ``target_cp``,
    ``target_cs`` (m/s) and ``density`` (kg/m^3), one compiled, vmapped call.

    Every target runs ``iterations`` steps of the single fit's step (2 simulations
    each, P and S, forward + reverse); a target within ``tol`` stops moving. See
    the module docstring. ``dtype``: "float32"/"float64" (default: float64 when
    jax_enable_x64 is on). Returns a ``BatchFit``; each fit's history holds the
    iterations, and the reported (kn, ks) is the first iterate within ``tol`` (as
    in the single fit), or the best iterate when none is.
    """
    tp = np.atleast_1d(np.asarray(target_cp, float))
    tsv = np.atleast_1d(np.asarray(target_cs, float))
    rho = np.broadcast_to(np.atleast_1d(np.asarray(density, float)), tp.shape)
    if not (tp.shape == tsv.shape == rho.shape) or tp.ndim != 1:
        raise InputError("target_cp, target_cs and density must be 1-D of equal length")
    for a, b, c in zip(tp, tsv, rho):
        check_fit_inputs(a, b, spacing, c, orientation, kind, tol)
    dtype = working_dtype(dtype)
    iterations = int(iterations)
    specs = [ws.build_specimen(float(spacing), orientation, kind, mode, True,
                               bool(rotations), width) for mode in ("p", "s")]
    # Host-side start: the single fit's dimensional start, window and step counts.
    mass = node_mass(rho, spacing)
    theta0 = optim.stiffness_theta(mass * (tp / spacing) ** 2,
                                   mass * (tsv / spacing) ** 2)
    kn0, ks0 = optim.stiffness_from_theta(theta0)
    c_nom = np.stack([ws.nominal_speed(spec, mass, kn0, ks0) for spec in specs], 1)
    every = _steps_per_sample(specs, mass, kn0, ks0, c_nom)
    program = _batch_program(specs, every, iterations, float(tol), float(max_log_step))
    log_targets = np.log(np.stack([tp, tsv], 1))
    args = tuple(jnp.asarray(x, dtype) for x in (theta0, log_targets, mass, c_nom))
    start = time.perf_counter()
    thetas, speeds = jax.block_until_ready(program(*args))
    seconds = time.perf_counter() - start
    start = time.perf_counter()
    jax.block_until_ready(program(*args))
    seconds_run = time.perf_counter() - start
    thetas, speeds = np.asarray(thetas), np.asarray(speeds)
    n_sim = 2 * iterations
    fits = [_member_fit(thetas[m], speeds[m], tp[m], tsv[m], tol, iterations,
                        simulations=n_sim, spacing=float(spacing),
                        density=float(rho[m]), mass=float(mass[m]),
                        orientation=orientation, kind=kind, rotations=bool(rotations),
                        width=float(width), seconds=seconds_run / len(tp))
            for m in range(len(tp))]
    return BatchFit(fits=fits, seconds=seconds, seconds_run=seconds_run,
                    simulations=n_sim * len(tp), throughput=len(tp) / seconds_run,
                    simulations_per_second=n_sim * len(tp) / seconds_run)
