"""``model="3d"``: the 1-D inversion refined through the 3-D shaft-in-soil scene.

A 3-D inversion from scratch would need hundreds of 3-D runs; this one needs a
handful. The 1-D rod (``inverse.sonic_echo``) chooses the number of defects and
gives the starting point; the chosen model is then refined through
``dshaft.scenes.shaft_wave`` (a coarse lattice: ``diameter / SPACINGS``), which
sees what a rod cannot: the sensor's distance from the hammer, the near field
under it, a wide shaft's lateral inertia and the soil's 3-D radiation.

Unknowns refined in 3-D: the wave speed, the pulse width, the soil's shear-wave
speeds (one scale), and each defect's top, thickness and area ratio (bounded on
the side of one of the kind the 1-D fit found). The length stays at the 1-D
estimate (it sets the lattice, which is static) and its interval is the 1-D
one. Steps: Levenberg-Marquardt on the Jacobian of the residual, one
Newton steps with a Levenberg-Marquardt damping, the gradient by reverse mode
through ``dshaft.run`` and the Hessian by forward differences of it (one gradient
per unknown) at the start, for ``iterations`` steps, then the Hessian again at
the optimum; the Laplace posterior at the last, its
data part scaled for the residual's correlation as in ``inverse.laplace``. The
evidence by order is the 1-D fit's (a note says so). Only the first record is
used.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft.scenes.shaft_wave import shaft_wave
from inverse import laplace as lp
from inverse.problem import PRIOR_SD, Bound
from inverse.report import interval

SPACINGS = 6  # lattice spacings across the diameter
ITERATIONS = 4
SAFETY = 0.9  # of the critical step at the fastest speed sought
# Bond damping ratio: damps the coarse lattice's own highest modes, which an
# undamped lattice rings with for the whole record (examples/sonic_echo_forward).
DAMPING = 0.03
DRAWS = 2000


def invert(records, prior, max_defects, sensor_radius, progress, seed, start_time,
           iterations: int = ITERATIONS, spacing: float | None = None):
    from inverse.fitting import Fit
    fit = Fit(records, prior, max_defects, 6, 40)
    fit.run(progress)
    first = fit.report(0.0, seed)
    order = max(first.evidence, key=first.evidence.get)
    problem = Problem3D(fit, first, order, sensor_radius, spacing)
    theta = problem.start()
    cost, grad = problem.value_and_grad(theta)
    hessian = problem.hessian(theta, grad)
    lam = 1e-2
    for _ in range(iterations):
        step = np.linalg.solve(hessian + lam * np.diag(1.0 + np.abs(np.diag(hessian))),
                               -grad)
        trial_cost, trial_grad = problem.value_and_grad(theta + step)
        if trial_cost < cost:
            theta, cost, grad, lam = theta + step, trial_cost, trial_grad, lam * 0.3
        else:
            lam *= 10.0
    # The Hessian is taken once at the start (one gradient per unknown, the
    # dearest part) and once at the optimum, for the posterior.
    hessian = problem.hessian(theta, grad)
    return problem.report(theta, hessian, first, time.perf_counter() - start_time,
                          seed)


@dataclasses.dataclass
class Problem3D:
    """The 3-D refinement of one order's 1-D optimum."""

    fit: object
    first: object
    order: int
    sensor_radius: float | None
    spacing: float | None

    def __post_init__(self):
        prior = self.fit.prior
        best = self.first
        self.length = best.length["value"]
        self.spacing = self.spacing or prior.diameter / SPACINGS
        radius = self.sensor_radius
        if radius is not None and np.ndim(radius):
            radius = float(np.ravel(radius)[0])
        if radius is None and self.fit.records[0].sensor_radius is not None:
            radius = float(self.fit.records[0].sensor_radius[0])
        self.radius = radius if radius is not None else prior.diameter / 4.0
        self.kinds = [d["kind"] for d in best.defects]
        self.bounds = [Bound(*prior.wave_speed_range), None, Bound(0.5, 2.0, log=True)]
        _, pulses = self.fit.layout.unpack(jnp.asarray(self.fit.thetas[self.order]))
        pulse = pulses[0]
        width = float(pulse.get("width", self.fit.data[0].width))
        self.onset = float(pulse.get("onset", self.fit.data[0].onset))
        self.bounds[1] = Bound(0.6 * width, 1.6 * width, log=True)
        self.values = [best.wave_speed["value"], width, 1.0]
        for d in best.defects:
            ratio = (1.01, 2.0) if d["kind"] == "bulge" else (0.2, 0.99)
            self.bounds += [Bound(0.0, self.length), Bound(0.1, 3.0, log=True),
                            Bound(*ratio, log=True)]
            self.values += [d["top"]["value"], d["thickness"]["value"],
                            float(np.clip(d["area_ratio"]["value"], *ratio))]
        self.scene = self._build()
        self.dt = self._time_step()

    def _build(self):
        prior = self.fit.prior
        defects = [dshaft.Defect(k if k != "soft_toe" else "neck", top, h, r)
                   for k, (top, h, r) in zip(self.kinds, np.reshape(self.values[3:],
                                                                   (-1, 3)))]
        soil = [s for s in prior.soil if s.top < self.length]
        soil = [dataclasses.replace(s, bottom=self.length + 100.0) if k == len(soil) - 1
                else s for k, s in enumerate(soil)]
        return shaft_wave(length=self.length, diameter=prior.diameter,
                          spacing=self.spacing,
                          concrete=dshaft.Material(prior.density * self.values[0]**2,
                                                   0.2, prior.density),
                          soil=soil, defects=defects, toe=prior.toe,
                          hammer=dshaft.Hammer(pulse_width=self.values[1]),
                          sensors=((self.radius, 0.0),),
                          extent=max(0.5 * prior.diameter, 4 * self.spacing),
                          depth_below_toe=4 * self.spacing, damping=DAMPING)

    def _time_step(self):
        from dshaft.mechanics.timestep import critical_time_step
        fast = self._params(self.start_at(self.fit.prior.wave_speed_range[1]))
        engine = self.scene.config.model.engine_params(fast)
        return SAFETY * critical_time_step(self.scene.config, engine)

    def start_at(self, wave_speed):
        theta = self.start()
        theta[0] = self.bounds[0].theta(wave_speed)
        return theta

    def start(self) -> np.ndarray:
        return np.array([b.theta(v) for b, v in zip(self.bounds, self.values)])

    def _params(self, theta):
        v = [b.value(t) for b, t in zip(self.bounds, theta)]
        prior = self.fit.prior
        p = dict(self.scene.params)
        p["concrete"] = dict(p["concrete"], youngs=prior.density * v[0] ** 2)
        p["hammer"] = dict(p["hammer"], pulse_width=v[1])
        p["soil"] = [dict(s, shear_wave_speed=s["shear_wave_speed"] * v[2])
                     for s in p["soil"]]
        p["defects"] = [dict(d, top=v[3 + 3 * j], thickness=v[4 + 3 * j],
                             area_ratio=v[5 + 3 * j])
                        for j, d in enumerate(p["defects"])]
        return p

    def residual(self, theta):
        scene = dataclasses.replace(self.scene, params=self._params(theta))
        data = self.fit.data[0]
        duration = float(data.times[-1]) - self.onset + self.dt
        result = dshaft.run(scene, duration=duration, dt=self.dt, energy=False)
        head = -result.receivers["velocity"][:, 0, 2]
        m = jnp.interp(jnp.asarray(data.times) - self.onset,
                       jnp.asarray(result.times), head, left=0.0, right=0.0)
        out = []
        for s in range(data.velocity.shape[1]):
            d = jnp.asarray(data.velocity[:, s])
            scale = jnp.dot(d, m) / jnp.maximum(jnp.dot(m, m), 1e-300)
            out.append((d - scale * m) / data.noise[s])
        return jnp.concatenate(out)

    def cost(self, theta):
        r = self.residual(theta)
        return 0.5 * jnp.sum(r**2) + 0.5 * jnp.sum(theta**2) / PRIOR_SD**2

    def value_and_grad(self, theta):
        """(cost, gradient (p,)): reverse mode through ``dshaft.run``."""
        value, grad = jax.value_and_grad(self.cost)(jnp.asarray(theta))
        return float(value), np.asarray(grad)

    def hessian(self, theta, grad, step: float = 1e-4):
        """(p, p) the cost's Hessian by forward differences of its gradient (one
        reverse-mode gradient per unknown: the engine's checkpointed rollout has
        no forward mode), symmetrised."""
        cols = [(self.value_and_grad(theta + step * e)[1] - grad) / step
                for e in np.eye(theta.size)]
        h = np.stack(cols, axis=1)
        return 0.5 * (h + h.T)

    def report(self, theta, hessian, first, seconds, seed):
        r = np.asarray(self.residual(jnp.asarray(theta)))
        data = self.fit.data[0]
        n = data.velocity.shape[0]
        # The Hessian is of the white-noise cost; the correlated residuals'
        # n / tau effective samples of variance v scale its data part by 1/(v tau).
        noise = lp.NoiseModel.from_residual(r, (slice(0, r.size),))
        v = max(float(np.mean(r**2)), 1e-300)
        prior = np.eye(theta.size) / PRIOR_SD**2
        h = (hessian - prior) / (v * noise.tau[0]) + prior
        w, vecs = np.linalg.eigh(h)
        h = (vecs * np.maximum(w, 1.0 / PRIOR_SD**2)) @ vecs.T
        post = lp.Posterior(theta, np.linalg.inv(h), float("nan"),
                            noise.log_likelihood(r))
        draws = post.samples(DRAWS, seed)
        values = [np.asarray(b.value(jnp.asarray(draws[:, k])))
                  for k, b in enumerate(self.bounds)]
        best = [float(b.value(t)) for b, t in zip(self.bounds, theta)]
        defects = []
        for j, kind in enumerate(self.kinds):
            defects.append({"kind": kind, **{
                q: interval(best[3 + 3 * j + i], values[3 + 3 * j + i])
                for i, q in enumerate(("top", "thickness", "area_ratio"))}})
        fitted = data.velocity - (r * np.repeat(data.noise, n)).reshape(
            data.velocity.shape[1], n).T
        misfit = math.sqrt(float(np.sum((data.velocity - fitted) ** 2)) /
                           float(np.sum(data.velocity ** 2)))
        notes = list(first.notes) + [
            f"3-D refinement: shaft_wave at spacing {self.spacing:.3g} m, sensor "
            f"{self.radius:.3g} m from the hammer; the length is the 1-D estimate "
            "and the evidence by order is the 1-D fit's",
            f"3-D log-likelihood at the optimum: {post.log_likelihood:.1f}"]
        if len(self.fit.data) > 1:
            notes.append("3-D: only the first record was used")
        return dataclasses.replace(
            first, wave_speed=interval(best[0], values[0]), defects=sorted(
                defects, key=lambda d: d["top"]["value"]), misfit=misfit,
            seconds=seconds, model="3d",
            records=[{"times": data.times, "measured": data.velocity,
                      "fitted": fitted}],
            notes=notes)
