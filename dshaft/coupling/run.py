"""``run_curing``: a curing-stress scene forward in time (what ``dshaft.run`` calls).

Each output interval (``sample_every``, s) runs the heat network's explicit steps
in one compiled chunk and then one quasi-static increment of the mechanics
(``dshaft.coupling.curing.mechanics_step``), both on the host loop, so that Ctrl-C
or a failure keeps (and saves) the intervals computed so far. ``curing_history``
is the same coupled interval under ``lax.scan``, for ``jax.grad``.
"""

from __future__ import annotations

import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft._util import working_dtype
from dshaft.coupling import curing as cc
from dshaft.coupling import summary as sm
from dshaft.errors import InputError
from dshaft.mechanics.simulator import make_simulator
from dshaft.result import HostLoop
from dshaft.thermal import run as thermal_run
from dshaft.thermal.config import device_geometry
from dshaft.thermal.materials import check_radius
from dshaft.thermal.step import run_box

CG_TOL = {"float64": 1e-8, "float32": 1e-5}  # relative residual of each solve
CG_MAX_ITERATIONS = 20000


def split_params(config, params: dict) -> tuple[dict, dict]:
    """(thermal params, law params) of a curing scene's params."""
    law = {k: params[k] for k in cc.laws.DEFAULTS}
    thermal = {k: v for k, v in params.items() if k not in cc.laws.DEFAULTS}
    return thermal, law


class Coupled:
    """The compiled pieces of a coupled run at one interval and time step."""

    def __init__(self, config, thermal_params, dt, interval, dtype):
        tc = config.thermal
        self.config = config
        self.dt, self.n_sub, self.h_crit = thermal_run._time_step(
            tc, thermal_params, dt, float(interval), dtype)
        box = run_box(tc, thermal_params)
        self.chunk = thermal_run.compiled_chunk(tc, (0,), 1, self.n_sub, "diffrax",
                                                *(() if box is None else (box,)))
        self.sim = make_simulator(tc, thermal_params)
        self.geom = device_geometry(tc, dtype)
        self.mech = _mechanics_program(config)
        self.arrays = cc.device_arrays(config, dtype)

    def node_fields(self, state):
        flat = self.config.nodes
        return (state.temperature.reshape(-1)[flat], state.hydration.reshape(-1)[flat])

    def interval(self, thermal_params, law, state, carry, dt_arr, tol, max_iterations):
        obs_t, state = self.chunk(thermal_params, self.geom, state, state.time, dt_arr)
        temp, alpha = self.node_fields(state)
        carry, obs_m = self.mech(law, carry, temp, alpha, tol, self.arrays,
                                 max_iterations)
        return state, carry, obs_t, obs_m


@functools.lru_cache(maxsize=16)
def _mechanics_program(config):
    def step(law, carry, temp, alpha, tol, arrays, max_iterations):
        view = cc.View(config, arrays)
        return cc.mechanics_step(view, law, carry, temp, alpha, tol, max_iterations)

    return jax.jit(step, static_argnums=(6,))


def run_curing(scene, duration=None, n_steps=None, dt=None, sample_every=3600.0,
               output=None, progress: bool = False, dtype=None, tol: float | None = None,
               max_iterations: int = CG_MAX_ITERATIONS, snapshots=None,
               snapshot_path=None, **kwargs):
    """Integrate a curing-stress scene for ``duration`` s (or ``n_steps`` output
    intervals), one mechanics increment per ``sample_every`` s; ``dt``: the heat
    network's step (None: 0.95 x its stability limit, fitted to the interval);
    ``tol``/``max_iterations``: the CG solves' (default tol 1e-8 in float64, 1e-5
    in float32). Returns a ``dshaft.Result`` whose
    ``summary`` holds the cracking verdict (``dshaft.coupling.summary``) and whose
    ``fields`` hold the crack list and the cracking index over time."""
    if kwargs:
        checks.unknown_keys("dshaft.run arguments (curing)", kwargs, [
            "duration", "n_steps", "dt", "sample_every", "output", "progress", "dtype",
            "tol", "max_iterations"])
    checks.positive("sample_every", sample_every, "s")
    if snapshots is not None or snapshot_path is not None:
        raise InputError("snapshots are not written for curing scenes yet: the crack "
                         "list and the index history are in the output file")
    if (duration is None) == (n_steps is None):
        raise InputError("give exactly one of duration (seconds) or n_steps (intervals)")
    n = (int(n_steps) if n_steps is not None
         else max(1, math.ceil(float(duration) / float(sample_every) - 1e-9)))
    if n < 1 or (n_steps is not None and int(n_steps) != n_steps):
        raise InputError(f"n_steps={n_steps!r} must be a positive integer")
    config = scene.config
    dtype = working_dtype(dtype)
    tol = CG_TOL[np.dtype(dtype).name] if tol is None else tol
    checks.positive("tol", tol)
    check_radius(config.thermal, {k: v for k, v in scene.params.items()
                                  if k not in cc.laws.DEFAULTS})
    cast = functools.partial(jax.tree_util.tree_map, lambda x: jnp.asarray(x, dtype))
    thermal_params, law = (cast(p) for p in split_params(config, scene.params))
    coupled = Coupled(config, split_params(config, scene.params)[0], dt, sample_every,
                      dtype)
    state = coupled.sim.init(thermal_params, cast(scene.state))
    temp, alpha = coupled.node_fields(state)
    carry = cc.initial_carry(config, law, temp, alpha, dtype)
    recorder = sm.Recorder(config, float(state.time))
    dt_arr = jnp.asarray(coupled.dt, dtype)
    seconds = {"thermal": 0.0, "mechanics": 0.0}
    failure = None
    with HostLoop(progress, n) as loop:
        try:
            for _ in range(n):
                t0 = time.perf_counter()
                obs_t, state = coupled.chunk(thermal_params, coupled.geom, state,
                                             state.time, dt_arr)
                jax.block_until_ready(state.temperature)
                t1 = time.perf_counter()
                temp, alpha = coupled.node_fields(state)
                carry, obs_m = coupled.mech(law, carry, temp, alpha,
                                            jnp.asarray(tol, dtype), coupled.arrays,
                                            int(max_iterations))
                obs_m = jax.device_get(obs_m)
                seconds["thermal"] += t1 - t0
                seconds["mechanics"] += time.perf_counter() - t1
                recorder.add(float(state.time), jax.device_get(obs_t), obs_m,
                             np.asarray(temp))
                loop.update(1)
        except Exception as exc:  # keep what was computed, then re-raise
            failure = exc
    result = recorder.result(scene, state, carry, coupled, seconds,
                             loop.interrupted or failure is not None)
    if output is not None:
        result.save(output)
    if failure is not None:
        raise failure
    return result


def curing_history(scene, n_intervals: int, sample_every: float, dt=None, dtype=None,
                   tol: float = 1e-10, max_iterations: int = CG_MAX_ITERATIONS):
    """``fn(params, state) -> (node index (n, N), broken (B,), max difference (n,))``:
    the coupled run of ``n_intervals`` intervals as one traced ``lax.scan`` (for
    ``jax.grad``). ``dt``: the heat step, fixed for the traced run (None: from the
    scene's own params, as ``run_curing`` chooses it)."""
    config = scene.config
    dtype = working_dtype(dtype)
    coupled = Coupled(config, split_params(config, scene.params)[0], dt, sample_every,
                      dtype)
    dt_arr = jnp.asarray(coupled.dt, dtype)

    def fn(params, state):
        thermal_params, law = split_params(config, params)
        state = coupled.sim.init(thermal_params, state)
        temp, alpha = coupled.node_fields(state)
        carry = cc.initial_carry(config, law, temp, alpha, dtype)

        def body(c, _):
            state, carry = c
            state, carry, obs_t, obs_m = coupled.interval(
                thermal_params, law, state, carry, dt_arr, jnp.asarray(tol, dtype),
                int(max_iterations))
            return (state, carry), (obs_m["index"], obs_t["difference"][0])

        (state, carry), (index, difference) = jax.lax.scan(
            body, (state, carry), None, length=int(n_intervals))
        return index, carry.broken, difference

    return fn
