"""Section 4, gradient cost: forward and ``jax.grad`` time and memory of a
1000-particle block against the number of steps, with the fitted exponents
(checkpointed chunks of ~sqrt(steps) keep memory near steps^0.5)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.bench.timing import best_of, memory_mb
from dshaft.bench.workloads import DT, observe_time, workload_block
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import make_simulator
from dshaft.rollout import rollout

# --quick fits the exponent through two points: each step count is one more
# compile of the forward and the gradient (~10 s of a 2-minute budget).
GRADIENT_STEPS = {True: [30, 300], False: [1000, 10000, 100000]}


def gradient_case(sim, params, state, n_steps: int) -> dict:
    """Seconds and MiB of the forward loss and of its gradient in ``kn``."""
    dt = jnp.asarray(DT, jnp.float64)

    def final(p, s):
        s, _ = rollout(sim, observe_time, p, s, 1, n_steps, dt)
        return jnp.sum(s.displacement**2)

    def loss(kn, s):
        return final(dict(params, kn=kn), s)

    fwd = jax.jit(final).lower(params, state).compile()
    grad = jax.jit(jax.grad(loss)).lower(params["kn"], state).compile()
    t_f = best_of(fwd, (params, state)).seconds
    t_g = best_of(grad, (params["kn"], state)).seconds
    return {"steps": n_steps, "forward_s": t_f, "grad_s": t_g,
            "grad_over_forward": t_g / t_f,
            "forward_memory_mb": memory_mb(fwd) or 0.0,
            "grad_memory_mb": memory_mb(grad) or 0.0}


def _exponent(steps: np.ndarray, values: np.ndarray) -> float | None:
    """Slope of log(value) against log(steps), None unless every value is > 0."""
    if not np.all(values > 0):
        return None
    return float(np.polyfit(np.log(steps), np.log(values), 1)[0])


def section(quick: bool) -> dict:
    """Section 4's result: method, rows and exponents."""
    scene = workload_block((5, 5, 10))  # 1000 particles
    sim = make_simulator(scene.config, scene.params)
    params, state = prepare(scene, jnp.float64, sim)
    rows = [gradient_case(sim, params, state, n) for n in GRADIENT_STEPS[quick]]
    steps = np.array([r["steps"] for r in rows])
    fit = {key: _exponent(steps, np.array([r[key] for r in rows]))
           for key in ("grad_s", "grad_memory_mb")}
    extra = np.array([r["grad_memory_mb"] - r["forward_memory_mb"] for r in rows])
    fit["grad_extra_memory_mb"] = _exponent(steps, extra)
    return {
        "method": (
            f"1000-particle bonded block, float64, path {sim.backend.describe()}; "
            "loss = sum of squared final displacements, jax.grad with respect to kn "
            "through dshaft.rollout (jax.checkpoint on chunks of ~sqrt(steps)); "
            "seconds: best of 1 after a warm-up; memory = XLA buffers of the "
            "compiled function; exponent = slope of log(value) against log(steps)"
        ),
        "rows": rows,
        "exponents": fit,
    }
