"""Calibrating the contact damping ratio to a target coefficient of restitution.

Two equal spheres collide head-on (``dshaft.scenes.binary_collision``) at relative
speed ``v``; the coefficient of restitution is measured from the simulation as
``e = (v_1 - v_0)_after / v`` (z components, after the contact has ended), and the
contact time ``t_c`` as the time the overlap stays positive (linear interpolation of
the last crossing). ``e`` is differentiable in ``params["damping"]`` (zeta) through
``dshaft.run``; the fit moves ``u = log zeta`` with the step of the stiffness fits
(``calibration.optim.gn_step``: optax Gauss-Newton, trust region ``MAX_LOG_STEP``) on
``r = log(e/e_target)``.

- Linear spring-dashpot: (5.28) is exact, ``zeta = -ln e/sqrt(pi^2 + ln^2 e)`` and
  ``t_c = pi/sqrt(k_n/m* - (C/2m*)^2)``; the fit reports the closed form beside its
  own result (they differ by the time discretisation, O(dt/t_c)).
- Hertz with the Tsuji-type dashpot of ``dshaft.contacts.hertz``: no closed form; the
  fit starts from the LIGGGHTS mapping ``sqrt(5/6) zeta(e)`` and reports ``e`` against
  impact speed around the calibrated point (``velocity_sweep``).

Steps: ``dt = t_c,est / steps_per_contact`` with ``t_c,est`` the undamped contact
time, ``pi sqrt(m*/k_n)`` (linear) or Hertz's ``2.87 (m*^2/(R* E*^2 v))^(1/5)``
(Johnson, Contact Mechanics, 1985, eq. 11.24); it only sizes the step.
SI units: m, kg, Pa, m/s, s.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import dshaft
from calibration import optim
from dshaft import checks, scenes
from dshaft._util import concrete, working_dtype
from dshaft.contacts.hertz import effective_moduli
from dshaft.contacts.kinematics import damping_ratio_from_restitution
from dshaft.errors import InputError
from dshaft.validation.reference import linear_contact_time

STEPS_PER_CONTACT = 2000
MAX_LOG_STEP = 1.0  # trust region in log zeta: at most a factor e per iteration


@dataclasses.dataclass
class RestitutionFit:
    """Result of ``fit_restitution`` (damping is the ratio zeta; SI units)."""

    damping: float
    restitution: float
    target: float
    iterations: int
    simulations: int
    contact_time: float
    contact: str
    radius: float
    density: float
    velocity: float
    youngs: float | None
    poisson: float | None
    kn: float | None
    converged: bool
    history: list
    velocity_sweep: list
    closed_form_damping: float | None = None
    closed_form_contact_time: float | None = None
    seconds: float = 0.0
    packing: str = "pair"
    orientation: str = ""
    rotations: bool = False
    kind: str = "collision"

    @property
    def rel_error(self) -> float:
        return abs(self.restitution / self.target - 1.0)

    @property
    def rel_error_closed_form(self) -> float | None:
        if self.closed_form_damping is None:
            return None
        if self.closed_form_damping == 0.0:
            return abs(self.damping)
        return abs(self.damping / self.closed_form_damping - 1.0)

    @property
    def spacing(self) -> float:
        """Particle diameter, m (the database key's 'spacing')."""
        return 2.0 * self.radius

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["rel_error"] = self.rel_error
        out["rel_error_closed_form"] = self.rel_error_closed_form
        out["spacing"] = self.spacing
        return out


def contact_time_estimate(scene, velocity: float) -> float:
    """Undamped contact time (s) used to size the step; see the module docstring."""
    p = scene.params
    mass = float(np.asarray(concrete(p["mass"])))
    m_star = 0.5 * mass
    if scene.config.contact == "linear":
        return math.pi * math.sqrt(m_star / float(concrete(p["kn"])))
    e_star, _ = effective_moduli(float(concrete(p["youngs"])),
                                 float(concrete(p["poisson"])))
    r_star = 0.5 * float(scene.config.radius[0])
    return 2.87 * (m_star**2 / (r_star * e_star**2 * velocity)) ** 0.2


class Collision(NamedTuple):
    """What ``measure_restitution`` returns: the ``restitution`` e (a jax scalar,
    differentiable in the scene's params), the ``contact_time`` (s), and the
    ``simulations`` run, their time step ``dt`` (s) and ``n_steps``."""

    restitution: jax.Array
    contact_time: float
    simulations: int
    dt: float
    n_steps: int


def measure_restitution(scene, velocity: float,
                        steps_per_contact: int = STEPS_PER_CONTACT,
                        dtype=None) -> Collision:
    """Restitution (differentiable in scene.params) and contact time (s) of a
    ``binary_collision`` scene with approach speed ``velocity`` (m/s); see
    ``Collision``. ``dtype``: "float32"/"float64" (default: float64 when
    jax_enable_x64 is on)."""
    dtype = working_dtype(dtype)
    t_est = contact_time_estimate(scene, velocity)
    zeta = float(np.asarray(concrete(scene.params["damping"])))
    dt = t_est / steps_per_contact
    # Record length in quarter contact times, so that nearby damping ratios and
    # impact speeds reuse one compiled run (n_steps depends on the factor only).
    factor = 1.3 / math.sqrt(max(1.0 - min(zeta, 0.9) ** 2, 1e-3))
    duration = math.ceil(4.0 * factor) / 4.0 * t_est
    radius = float(scene.config.radius[0])
    sims = 0
    for _ in range(6):
        n_steps = round(duration / dt)
        # Every step recorded: the end of contact is found between two samples.
        result = dshaft.run(scene, n_steps=n_steps, dt=dt, sample_every=1,
                            energy=False, dtype=dtype,
                            receivers={"position": [0, 1], "velocity": [0, 1]})
        sims += 1
        gap = np.asarray(concrete(result.receivers["position"][:, 1, 2]
                                  - result.receivers["position"][:, 0, 2]))
        gap = gap - 2.0 * radius
        vel = result.receivers["velocity"]
        rel_end = float(concrete(vel[-1, 1, 2] - vel[-1, 0, 2]))
        if gap[-1] > 0 and rel_end > 0:
            break
        duration *= 1.5
    else:
        raise InputError("the spheres did not separate; the damping ratio is too large "
                         "for a rebound (e -> 0)")
    times = np.asarray(concrete(result.times))
    inside = np.nonzero(gap <= 0)[0]
    last = int(inside[-1]) if inside.size else 0
    t0, t1, g0, g1 = times[last], times[last + 1], gap[last], gap[last + 1]
    contact_time = float(t0 + (t1 - t0) * (-g0) / (g1 - g0)) if g1 != g0 else float(t1)
    e = (vel[-1, 1, 2] - vel[-1, 0, 2]) / velocity
    return Collision(e, contact_time, sims, dt, n_steps)


def collision_scene(contact, radius, density, velocity, youngs, poisson, kn):
    checks.choice("contact", contact, ["linear", "hertz"])
    checks.positive("radius", radius, "m")
    checks.positive("density", density, "kg/m^3")
    checks.positive("velocity", velocity, "m/s")
    if contact == "hertz":
        checks.positive("youngs", youngs, "Pa")
        checks.in_range("poisson", poisson, -1.0, 0.5, low_open=True, high_open=True)
    elif kn is None:
        raise InputError("contact='linear' needs kn (N/m), e.g. kn=1e5")
    return scenes.binary_collision(radius=radius, density=density, velocity=velocity,
                                   contact=contact, youngs=youngs, poisson=poisson,
                                   kn=kn)


def _log_e_and_grad(scene, log_zeta, velocity, steps, dtype):
    """(log e, d log e / d log zeta, simulations) at damping ``exp(log_zeta)``."""

    def f(u):
        out = measure_restitution(scene.with_params(damping=jnp.exp(u)), velocity,
                                  steps, dtype)
        return jnp.log(out.restitution), out.simulations

    (value, sims), grad = jax.value_and_grad(f, has_aux=True)(
        jnp.asarray(log_zeta, dtype))
    return float(value), float(grad), int(sims)


def fit_restitution(target: float, contact: str = "hertz", radius: float = 0.01,
                    density: float = 2500.0, youngs: float = 7e10,
                    poisson: float = 0.22, velocity: float = 1.0,
                    kn: float | None = None, tol: float = 1e-4,
                    max_iterations: int = 20, steps_per_contact: int = STEPS_PER_CONTACT,
                    sweep=(0.25, 0.5, 1.0, 2.0, 4.0), progress: bool = False,
                    dtype=None) -> RestitutionFit:
    """Damping ratio zeta giving restitution ``target`` in (0, 1] at impact speed
    ``velocity`` (m/s), by gradients through simulated collisions.

    ``contact`` "hertz" (``youngs`` Pa, ``poisson``) or "linear" (``kn`` N/m).
    ``sweep``: factors of ``velocity`` at which e is reported at the fitted zeta.
    ``dtype``: "float32"/"float64" (default: float64 when jax_enable_x64 is on).
    """
    checks.restitution(target, "target")
    checks.positive("tol", tol)
    start = time.perf_counter()
    dtype = working_dtype(dtype)
    scene = collision_scene(contact, radius, density, velocity, youngs, poisson, kn)
    closed = float(damping_ratio_from_restitution(np.float64(target)))
    history, sims, iteration, converged = [], 0, 0, False
    if target == 1.0:
        zeta = 0.0
        e = measure_restitution(scene.with_params(damping=0.0), velocity,
                                steps_per_contact, dtype).restitution
        sims, converged = 1, True
        history.append({"iteration": 0, "damping": 0.0, "restitution": float(e)})
    else:
        theta = jnp.asarray([math.log(math.sqrt(5.0 / 6.0) * closed)], dtype)
        bounds = optim.unbounded(1)
        opt = optim.make_optimizer("gauss-newton", max_log_step=MAX_LOG_STEP)
        opt_state = opt.init(theta)
        bar = optim.progress_bar(progress, max_iterations)
        for iteration in range(1, max_iterations + 1):
            if bar is not None:
                bar.update(1)
            log_e, grad, n = _log_e_and_grad(scene, theta[0], velocity,
                                             steps_per_contact, dtype)
            sims += n
            history.append({"iteration": iteration, "damping": math.exp(theta[0]),
                            "restitution": math.exp(log_e)})
            residual = jnp.asarray([log_e - math.log(target)], dtype)
            if optim.converged(residual, tol):
                converged = True
                break
            step = optim.gn_step(opt, opt_state, theta, jnp.asarray([[grad]], dtype),
                                 residual, bounds)
            theta, opt_state = step.theta, step.opt_state
        if bar is not None:
            bar.close()
        zeta = math.exp(theta[0])
    fitted = scene.with_params(damping=zeta)
    measured = measure_restitution(fitted, velocity, steps_per_contact, dtype)
    e, t_c = measured.restitution, measured.contact_time
    sims += 1
    sweep_out = []
    for factor in sweep:
        v = float(factor) * velocity
        # Same config (no recompilation of the step): only the initial state differs.
        vel = np.array([[0.0, 0.0, 0.5 * v], [0.0, 0.0, -0.5 * v]])
        s = fitted.with_state(fitted.state._replace(velocity=vel))
        at_v = measure_restitution(s, v, steps_per_contact, dtype)
        sims += 1
        sweep_out.append({"velocity": v, "restitution": float(at_v.restitution),
                          "contact_time": float(at_v.contact_time)})
    linear = contact == "linear"
    t_closed = None
    if linear:
        t_closed = linear_contact_time(kn, float(scene.params["mass"]), closed)
    return RestitutionFit(
        damping=float(zeta), restitution=float(e), target=float(target),
        iterations=iteration, simulations=sims, contact_time=float(t_c),
        contact=contact, radius=float(radius), density=float(density),
        velocity=float(velocity), youngs=None if linear else float(youngs),
        poisson=None if linear else float(poisson), kn=float(kn) if linear else None,
        converged=converged, history=history, velocity_sweep=sweep_out,
        closed_form_damping=closed if linear else None,
        closed_form_contact_time=t_closed, seconds=time.perf_counter() - start)
