"""Gradient-based calibration of bond stiffnesses to wave speeds (replaces the seed's
trial-and-error search, 5.5.3.2).

Unknowns are ``theta = (log kn, log(ks/kn))`` (or ``log kn`` alone without an S
target): log space keeps both positive and makes the problem well conditioned,
because every lattice speed scales exactly as ``sqrt(stiffness/m)`` (the only time
scale of the lattice), so the first coordinate moves ``log c_p`` and ``log c_s`` by
the same amount and the second only their ratio. Residuals ``r = log(c/c_target)``
come from simulations (``wave_speed.measure_wave_speed``'s specimen and estimator);
their Jacobian ``J`` from ``jax.value_and_grad`` through the simulation, one
simulation (forward + reverse pass) per speed. The optax update is a Levenberg-
damped Gauss-Newton step ``-(J^T J + mu diag(J^T J))^-1 J^T r`` (``gauss_newton``)
chained with ``optax.clip(2)`` (a trust region in log space: at most a factor e^2
per iteration); ``optimizer="adam"``
uses ``optax.adam`` on the loss ``1/2 |r|^2`` instead (slower, for comparison).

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

import jax
import jax.numpy as jnp
import numpy as np
import optax

from calibration import wave_speed as ws
from dshaft import checks, scenes
from dshaft.errors import InputError

KS_RATIO_MIN = 1e-4
KS_RATIO_MAX = 1e2
_LOG_Q = (math.log(KS_RATIO_MIN), math.log(KS_RATIO_MAX))


def gauss_newton(damping: float = 1e-8) -> optax.GradientTransformationExtraArgs:
    """optax transformation: replace the gradient by the Gauss-Newton step.

    ``update(grads, state, params, jacobian=J (m, n), residual=r (m,))`` returns
    ``-(J^T J + mu diag(J^T J) + eps I)^-1 J^T r``. Columns of J set to zero (inactive
    coordinates at a bound) give a zero step in that coordinate.
    """

    def init(params):
        del params
        return optax.EmptyState()

    def update(updates, state, params=None, *, jacobian, residual, **extra):
        del updates, params, extra
        jtj = jacobian.T @ jacobian
        scale = jnp.maximum(jnp.max(jnp.diag(jtj)), 1e-30)
        lhs = jtj + damping * jnp.diag(jnp.diag(jtj)) + 1e-12 * scale * jnp.eye(
            jtj.shape[0], dtype=jtj.dtype)
        return -jnp.linalg.solve(lhs, jacobian.T @ residual), state

    return optax.GradientTransformationExtraArgs(init, update)


def make_optimizer(name, max_log_step: float = 2.0, learning_rate: float = 0.1):
    """The optax chain used by the fits: "gauss-newton" or "adam" (or a transform)."""
    if isinstance(name, optax.GradientTransformation):
        return name
    checks.choice("optimizer", name, ["gauss-newton", "adam"])
    if name == "adam":
        return optax.chain(optax.adam(learning_rate), optax.clip(max_log_step))
    return optax.chain(gauss_newton(), optax.clip(max_log_step))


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


def template_scene(spacing, density, orientation, shear: bool, rotations: bool):
    """The lattice whose stiffnesses are fitted (a small block; the measurement
    builds its own specimen of the same lattice)."""
    return scenes.fcc_block(cells=(1, 1, 2), spacing=spacing, density=density,
                            kn=1.0, ks=1.0 if shear else 0.0, fixed="none",
                            orientation=orientation, rotations=rotations)


def _params_from_theta(theta, mass, fixed_ks, dtype):
    kn = jnp.exp(theta[0])
    ks = kn * jnp.exp(theta[1]) if fixed_ks is None else jnp.asarray(fixed_ks, dtype)
    return {"mass": jnp.asarray(mass, dtype), "kn": kn, "ks": ks,
            "damping": jnp.zeros((), dtype), "friction": jnp.zeros((), dtype),
            "eps_max": jnp.zeros((), dtype), "gravity": jnp.zeros((), dtype),
            "youngs": jnp.zeros((), dtype), "poisson": jnp.zeros((), dtype),
            "loads": []}


@functools.lru_cache(maxsize=64)
def log_speed_and_grad(spec: ws.Specimen, every: int, fixed_ks: float | None):
    """Jitted ``(theta, mass, dt, t_end) -> (log c, d log c / d theta)``."""
    speed = ws.speed_function(spec, every)

    def log_speed(theta, mass, dt, t_end):
        params = _params_from_theta(theta, mass, fixed_ks, dt.dtype)
        return jnp.log(speed(params, dt, t_end))

    return jax.jit(jax.value_and_grad(log_speed))


def _measure(spec, theta, mass, fixed_ks, c_nom, dtype, every_floor=None):
    """(log c, gradient, simulations, c) with the window re-placed when needed.

    ``every_floor`` (a dict) keeps the steps per sample from shrinking during a fit,
    so that the compiled simulation is reused instead of recompiled.
    """
    kn = math.exp(theta[0])
    ks = kn * math.exp(theta[1]) if fixed_ks is None else fixed_ks
    dt_max = float(ws.stable_dt(spec, mass, kn, ks if spec.scene.config.shear else 0.0))
    sims = 0
    for _ in range(3):
        t_end = 4.0 * spec.width / c_nom
        every = ws.steps_per_sample(spec, t_end, dt_max)
        if every_floor is not None:
            every = max(every, every_floor.get(spec, 0))
            every_floor[spec] = every
        dt = t_end / (ws.N_SAMPLES * every)
        fn = log_speed_and_grad(spec, every, fixed_ks)
        value, grad = fn(jnp.asarray(theta, dtype), jnp.asarray(mass, dtype),
                         jnp.asarray(dt, dtype), jnp.asarray(t_end, dtype))
        sims += 1
        c = math.exp(float(value))
        if 0.8 <= c / c_nom <= 1.3:
            break
        c_nom = c
    return float(value), np.asarray(grad, float), sims, c


def check_fit_inputs(target_cp, target_cs, spacing, density, orientation, kind, tol):
    checks.positive("target_cp", target_cp, "m/s")
    if target_cs is not None:
        checks.positive("target_cs", target_cs, "m/s")
    checks.positive("spacing", spacing, "m")
    checks.positive("density", density, "kg/m^3")
    checks.choice("orientation", orientation, list(ws._ORIENTATIONS))
    checks.choice("kind", kind, list(ws._KINDS))
    checks.positive("tol", tol)
    if kind == "bar" and target_cs is not None:
        raise InputError("kind='bar' fits the bar speed only: give target_cp (the bar "
                         "speed, e.g. targets.bar) and target_cs=None")


def fit_wave_speeds(target_cp: float, target_cs: float | None = None,
                    spacing: float = 0.05, density: float = 2400.0,
                    orientation: str = "111", kind: str = "bulk",
                    rotations: bool = True, tol: float = 1e-3, ks: float = 0.0,
                    max_iterations: int = 30, optimizer="gauss-newton",
                    width: float = ws.DEFAULT_WIDTH, progress: bool = False,
                    kn0: float | None = None, ks0: float | None = None) -> WaveSpeedFit:
    """Fit kn (and ks when ``target_cs`` is given) so that the simulated lattice
    speeds along z of ``orientation`` match the targets (m/s) within ``tol``.

    ``kind="bulk"``: c_p and c_s of a laterally periodic specimen; ``kind="bar"``:
    the bar speed (give it as ``target_cp``). Without ``target_cs`` the shear
    stiffness is held at ``ks`` (0: a central-spring lattice). ``rotations``: the
    particles' rotational degrees of freedom (they change c_s). The starting point
    is dimensional, ``kn0 = m (c_p/d)^2``, ``ks0 = m (c_s/d)^2``, with the node mass
    ``m = rho d^3/sqrt 2``. See the module docstring for the method.
    """
    check_fit_inputs(target_cp, target_cs, spacing, density, orientation, kind, tol)
    start = time.perf_counter()
    dtype = ws._dtype()
    mass = float(density) * spacing**3 / math.sqrt(2.0)
    fit_ks = target_cs is not None
    fixed_ks = None if fit_ks else float(ks)
    shear = fit_ks or float(ks) > 0
    rot = bool(rotations) and shear
    spec_p = ws.build_specimen(float(spacing), orientation, kind, "p", shear, rot, width)
    spec_s = (ws.build_specimen(float(spacing), orientation, kind, "s", shear, rot, width)
              if fit_ks else None)
    kn_start = mass * (target_cp / spacing) ** 2 if kn0 is None else float(kn0)
    theta = np.array([math.log(kn_start)])
    if fit_ks:
        ks_start = mass * (target_cs / spacing) ** 2 if ks0 is None else float(ks0)
        theta = np.array([theta[0], np.clip(math.log(ks_start / kn_start), *_LOG_Q)])
    targets = np.log([target_cp] + ([target_cs] if fit_ks else []))
    opt = make_optimizer(optimizer)
    opt_state = opt.init(jnp.asarray(theta))
    ks_init = kn_start * math.exp(theta[1]) if fit_ks else float(ks)
    c_nom = [ws.nominal_speed(spec_p, mass, kn_start, ks_init if shear else 0.0)]
    if fit_ks:
        c_nom.append(ws.nominal_speed(spec_s, mass, kn_start, ks_init))
    history, sims, pinned, best, floors = [], 0, 0, None, {}
    feasible, converged, reason = True, False, ""
    bar = _bar(progress, max_iterations)
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        values, rows = [], []
        for k, spec in enumerate([spec_p] + ([spec_s] if fit_ks else [])):
            value, grad, n_sim, c = _measure(spec, theta, mass, fixed_ks, c_nom[k], dtype,
                                               floors)
            sims += n_sim
            c_nom[k] = c
            values.append(value)
            rows.append(grad)
        residual = np.array(values) - targets
        jac = np.array(rows)
        speeds = np.exp(values)
        rel = np.abs(speeds / np.exp(targets) - 1.0)
        loss = 0.5 * float(residual @ residual)
        record = {"iteration": iteration, "kn": math.exp(theta[0]),
                  "ks": math.exp(theta[0] + theta[1]) if fit_ks else fixed_ks,
                  "cp": float(speeds[0]), "cs": float(speeds[1]) if fit_ks else None,
                  "loss": loss, "max_rel_error": float(rel.max())}
        history.append(record)
        if best is None or loss < best["loss"]:
            best = record
        if bar is not None:
            bar.update(1)
            bar.set_postfix(err=f"{rel.max():.2e}")
        if rel.max() <= tol:
            converged = True
            break
        active = np.ones(len(theta))
        if fit_ks:
            at_low = theta[1] <= _LOG_Q[0] + 1e-9
            at_high = theta[1] >= _LOG_Q[1] - 1e-9
            outward = _gn_direction(jac, residual)[1]
            if (at_low and outward < 0) or (at_high and outward > 0):
                active[1] = 0.0
                pinned += 1
                if pinned >= 2 and len(history) >= 2 and (
                        history[-2]["loss"] - loss <= 1e-3 * history[-2]["loss"]):
                    feasible = False
                    reason = _infeasible_reason(orientation, rot, speeds, target_cp,
                                                target_cs, at_low)
                    break
            else:
                pinned = 0
        grad = jac.T @ residual
        updates, opt_state = opt.update(
            jnp.asarray(grad), opt_state, jnp.asarray(theta),
            jacobian=jnp.asarray(jac * active[None, :]), residual=jnp.asarray(residual))
        theta = np.asarray(theta + np.asarray(updates) * active, float)
        if fit_ks:
            theta[1] = float(np.clip(theta[1], *_LOG_Q))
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


def _gn_direction(jac, residual):
    return np.asarray(gauss_newton().update(
        None, None, jacobian=jnp.asarray(jac), residual=jnp.asarray(residual))[0])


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


def _bar(enabled, total):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="it", desc="calibrate", leave=False)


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


def _batch_program(spec_p, spec_s, every_p, every_s, iterations, max_log_step):
    """jit(vmap(member)): ``iterations`` Gauss-Newton steps per target in one call."""
    fn_p = ws.speed_function(spec_p, every_p)
    fn_s = ws.speed_function(spec_s, every_s)
    gn = gauss_newton()

    def log_speed(fn, spec, theta, mass, c_nom):
        kn = jnp.exp(theta[0])
        ks = kn * jnp.exp(theta[1])
        t_end = 4.0 * spec.width / c_nom
        every = every_p if spec is spec_p else every_s
        dt = jnp.minimum(t_end / (ws.N_SAMPLES * every),
                         ws.stable_dt(spec, mass, kn, ks))
        dt = jax.lax.stop_gradient(dt)
        params = _params_from_theta(theta, mass, None, theta.dtype)
        return jnp.log(fn(params, dt, t_end))

    def member(theta, log_target, mass, c_nom):
        def body(carry, _):
            theta, c_nom = carry
            vp, gp = jax.value_and_grad(log_speed, 2)(fn_p, spec_p, theta, mass, c_nom[0])
            vs, gs = jax.value_and_grad(log_speed, 2)(fn_s, spec_s, theta, mass, c_nom[1])
            residual = jnp.stack([vp, vs]) - log_target
            jac = jnp.stack([gp, gs])
            low = (theta[1] <= _LOG_Q[0] + 1e-9) | (theta[1] >= _LOG_Q[1] - 1e-9)
            jac = jac.at[:, 1].multiply(jnp.where(low, 0.0, 1.0))
            step, _ = gn.update(None, None, jacobian=jac, residual=residual)
            step = jnp.clip(step, -max_log_step, max_log_step)
            done = jnp.max(jnp.abs(jnp.expm1(residual))) <= 1e-4
            new = jnp.where(done, theta, theta + step)
            new = new.at[1].set(jnp.clip(new[1], *_LOG_Q))
            c_new = jax.lax.stop_gradient(jnp.exp(jnp.stack([vp, vs])))
            return (new, c_new), (theta, jnp.exp(jnp.stack([vp, vs])))

        _, (thetas, speeds) = jax.lax.scan(body, (theta, c_nom), None, length=iterations)
        return thetas, speeds

    return jax.jit(jax.vmap(member))


def fit_wave_speeds_batch(target_cp, target_cs, density, spacing: float = 0.05,
                          orientation: str = "111", kind: str = "bulk",
                          rotations: bool = True, iterations: int = 6,
                          tol: float = 1e-3, width: float = ws.DEFAULT_WIDTH,
                          max_log_step: float = 1.0) -> BatchFit:
    """Calibrate (kn, ks) for many materials at once: arrays ``target_cp``,
    ``target_cs`` (m/s) and ``density`` (kg/m^3), one compiled, vmapped call.

    Every target runs ``iterations`` Gauss-Newton steps (2 simulations each, P and
    S, forward + reverse); a target that reaches ``1e-4`` stops moving. The time
    step of each target is traced: ``min(t_end/n, SAFETY h_crit)`` with the static
    step count ``n`` sized on the host with a 1.5x margin (``stable_dt`` bounds
    ``h_crit`` on traced stiffnesses). Returns a ``BatchFit``; each fit's history
    holds the iterations, and the reported (kn, ks) is the best iterate.
    """
    tp = np.atleast_1d(np.asarray(target_cp, float))
    tsv = np.atleast_1d(np.asarray(target_cs, float))
    rho = np.broadcast_to(np.atleast_1d(np.asarray(density, float)), tp.shape)
    if not (tp.shape == tsv.shape == rho.shape) or tp.ndim != 1:
        raise InputError("target_cp, target_cs and density must be 1-D of equal length")
    for a, b, c in zip(tp, tsv, rho):
        check_fit_inputs(a, b, spacing, c, orientation, kind, tol)
    dtype = ws._dtype()
    spec_p = ws.build_specimen(float(spacing), orientation, kind, "p", True,
                               bool(rotations), width)
    spec_s = ws.build_specimen(float(spacing), orientation, kind, "s", True,
                               bool(rotations), width)
    mass = rho * spacing**3 / math.sqrt(2.0)
    kn0 = mass * (tp / spacing) ** 2
    q0 = np.clip(np.log((tsv / tp) ** 2), *_LOG_Q)
    theta0 = np.stack([np.log(kn0), q0], 1)
    c_nom = np.stack([ws.nominal_speed(spec_p, mass, kn0, kn0 * np.exp(q0)),
                      ws.nominal_speed(spec_s, mass, kn0, kn0 * np.exp(q0))], 1)
    every = []
    for k, spec in enumerate((spec_p, spec_s)):
        dt_max = ws.stable_dt(spec, mass, kn0, kn0 * np.exp(q0))
        t_end = 4.0 * spec.width / c_nom[:, k]
        every.append(math.ceil(1.5 * max(
            ws.steps_per_sample(spec, float(t), float(h)) for t, h in zip(t_end, dt_max))))
    program = _batch_program(spec_p, spec_s, every[0], every[1], int(iterations),
                             float(max_log_step))
    args = (jnp.asarray(theta0, dtype), jnp.asarray(np.log(np.stack([tp, tsv], 1)), dtype),
            jnp.asarray(mass, dtype), jnp.asarray(c_nom, dtype))
    start = time.perf_counter()
    thetas, speeds = jax.block_until_ready(program(*args))
    seconds = time.perf_counter() - start
    start = time.perf_counter()
    jax.block_until_ready(program(*args))
    seconds_run = time.perf_counter() - start
    thetas, speeds = np.asarray(thetas), np.asarray(speeds)
    fits = []
    n_sim = 2 * int(iterations)
    for m in range(len(tp)):
        err = np.max(np.abs(speeds[m] / np.array([tp[m], tsv[m]]) - 1.0), axis=1)
        best = int(np.argmin(err))
        history = [{"iteration": i + 1, "kn": float(np.exp(thetas[m, i, 0])),
                    "ks": float(np.exp(thetas[m, i].sum())), "cp": float(speeds[m, i, 0]),
                    "cs": float(speeds[m, i, 1]), "max_rel_error": float(err[i])}
                   for i in range(int(iterations))]
        at_bound = thetas[m, best, 1] <= _LOG_Q[0] + 1e-9 or thetas[m, best, 1] >= \
            _LOG_Q[1] - 1e-9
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
        fits.append(WaveSpeedFit(
            kn=history[best]["kn"], ks=history[best]["ks"], cp=history[best]["cp"],
            cs=history[best]["cs"], target_cp=float(tp[m]), target_cs=float(tsv[m]),
            iterations=best + 1, simulations=n_sim, history=history, feasible=feasible,
            converged=bool(err[best] <= tol),
            reason=reason,
            spacing=float(spacing), density=float(rho[m]), mass=float(mass[m]),
            orientation=orientation, kind=kind, rotations=bool(rotations), tol=float(tol),
            width=float(width), seconds=seconds_run / len(tp)))
    return BatchFit(fits=fits, seconds=seconds, seconds_run=seconds_run,
                    simulations=n_sim * len(tp), throughput=len(tp) / seconds_run,
                    simulations_per_second=n_sim * len(tp) / seconds_run)
