"""Section 6, float32 accuracy with displacement storage: the chain's first
arrival in float32 and float64 through dshaft, and the same chain integrated in
NumPy float32 with absolute positions (at the origin and 1 km from it)."""

from __future__ import annotations

import math

import numpy as np

from dshaft import scenes
from dshaft._util import DTYPES
from dshaft.bench.workloads import timed_run
from dshaft.mechanics import timestep
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import make_simulator

NODE = 5  # the ball whose first arrival is timed


def first_arrival(t: np.ndarray, v: np.ndarray, fraction: float = 0.01) -> float:
    """First time (s, interpolated) |v| reaches ``fraction`` m/s; NaN if never."""
    hit = np.nonzero(np.abs(v) >= fraction)[0]
    if hit.size == 0:
        return math.nan
    a = hit[0]
    if a == 0:
        return float(t[0])
    v0, v1 = abs(v[a - 1]), abs(v[a])
    return float(t[a - 1] + (t[a] - t[a - 1]) * (fraction - v0) / (v1 - v0))


def absolute_chain_f32(n: int, k: float, m: float, dt: float, steps: int, node: int,
                       offset: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, velocity of ``node``) of the chain in NumPy float32 with absolute
    positions ``offset + i`` m, the top ball kicked at -1 m/s, ball 0 fixed."""
    f32 = np.float32
    x = (offset + np.arange(n, dtype=np.float64)).astype(f32)
    v = np.zeros(n, f32)
    v[-1] = -1.0
    k, m, dt, one = f32(k), f32(m), f32(dt), f32(1.0)

    def force(x):
        ext = (x[1:] - x[:-1]) - one
        f = np.zeros(n, f32)
        f[:-1] += k * ext
        f[1:] -= k * ext
        f[0] = 0
        return f

    f = force(x)
    ts, vs = np.empty(steps), np.empty(steps)
    half = f32(0.5)
    for s in range(steps):
        v += half * dt * f / m
        v[0] = 0
        x += dt * v
        f = force(x)
        v += half * dt * f / m
        v[0] = 0
        ts[s], vs[s] = (s + 1) * float(dt), v[node]
    return ts, vs


def section(quick: bool) -> dict:
    """Section 6's result: the arrival per run, relative to float64's."""
    scene = scenes.ball_chain(100, restitution=1.0)
    cfg = scene.config
    dt = 0.5 * timestep.critical_time_step(cfg, scene.params)
    k, m = float(scene.params["kn"]), float(scene.params["mass"])
    n_steps = int(cfg.n_particles * math.sqrt(m / k) * 1.3 / dt)
    sim = make_simulator(cfg, scene.params)

    def observe(p, s):
        return s.time, s.velocity[NODE, 2]

    arrivals = {}
    for name, dtype in DTYPES.items():
        params, state = prepare(scene, dtype, sim)
        _, (_, (t, v)), _ = timed_run(sim, params, state, dt, n_steps, observe,
                                      n_steps, dtype)
        arrivals[name] = first_arrival(np.asarray(t, float), np.asarray(v, float))
    for offset in (0.0, 1000.0):
        t, v = absolute_chain_f32(cfg.n_particles, k, m, dt, n_steps, NODE, offset)
        arrivals[f"float32 absolute, chain at z+{offset:g} m"] = first_arrival(t, v)
    ref = arrivals["float64"]
    rows = [{"run": name, "arrival_s": a, "relative_to_float64": (a - ref) / ref}
            for name, a in arrivals.items()]
    return {"method": (
        f"100-ball undamped chain, dt = 0.5 h_crit, first time |v| of ball {NODE} "
        "exceeds 1 % of the impulse velocity; dshaft stores displacements from the "
        f"reference (path {sim.backend.describe()}); the 'absolute' rows integrate "
        "the same chain in NumPy float32 with absolute positions (offset along z)"),
        "rows": rows}
