"""The bench's workloads and the compiled forward run every timed section uses.

The throughput workload is the issue's: a bonded FCC block ('100', free, undamped),
d = 0.1 m, k = 1e6 N/m, m = 1 kg, random velocities of std 0.1 m/s with zero net
momentum, dt = 5e-5 s, 1000 steps. Every run goes through
``dshaft.make_simulator`` (which picks the force kernel and the time loop, and
names its choice: ``backend.describe()``) and ``dshaft.rollout``, compiled as
``dshaft.run`` compiles it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from dshaft import scenes
from dshaft.bench.timing import best_of
from dshaft.mechanics import sharding
from dshaft.mechanics.config import engine_params
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import Backend, Simulator, make_simulator
from dshaft.rollout import CompiledRollout
from dshaft.scene import Scene

SPACING, STIFFNESS, MASS, VELOCITY_STD, DT, STEPS = 0.1, 1e6, 1.0, 0.1, 5e-5, 1000


def cells_for(n_particles: int) -> tuple[int, int, int]:
    """Cubic cell counts of the FCC block closest to ``n_particles`` (4 a cell)."""
    c = max(1, round((n_particles / 4) ** (1 / 3)))
    return (c, c, c)


def with_random_velocity(scene: Scene, seed: int = 0) -> Scene:
    """``scene`` with normal random velocities, std ``VELOCITY_STD`` m/s, zero net
    momentum."""
    rng = np.random.default_rng(seed)
    vel = rng.normal(0.0, VELOCITY_STD, scene.state.velocity.shape)
    return scene.with_state(scene.state._replace(velocity=vel - vel.mean(0)))


def workload_block(cells: tuple[int, int, int], seed: int = 0) -> Scene:
    """The bonded FCC block of the throughput workload (no fixed nodes, undamped)."""
    scene = scenes.fcc_block(cells=cells, spacing=SPACING, kn=STIFFNESS, fixed="none")
    return with_random_velocity(scene.with_params(mass=np.float64(MASS)), seed)


def observe_time(params, state):
    """The observation of a bare forward run: the time alone."""
    return state.time


class Forward(NamedTuple):
    """A compiled forward run of a scene and the arguments it was compiled for.

    ``compiled(*args)`` -> (final state, observations, loop carry); ``args`` =
    (params, initial state, dt) in the run's dtype; ``backend``: the kernel and
    loop ``make_simulator`` chose; ``sim``: the simulator."""

    compiled: Any
    args: tuple
    backend: Backend
    sim: Simulator


def forward(scene: Scene, dtype, n_steps: int, kernel: str = "auto",
            dt: float = DT, devices: int = 1) -> Forward:
    """``n_steps`` steps of ``scene`` in ``dtype`` (a jnp float type), one
    observation at the end: ``dshaft.rollout`` as ``dshaft.run`` compiles it (it
    returns the loop's carry too, see ``rollout(keep_inner=)``), on the kernel
    ``make_simulator(config, params, kernel)`` picks; over ``devices`` devices laid
    out as ``dshaft.run(devices=)`` lays them out (``dshaft.mechanics.sharding``)."""
    sim = make_simulator(scene.config, scene.params, kernel)
    engine = None
    if devices > 1:
        engine = sharding.replicate(engine_params(scene.config, scene.params), devices)
    params, state = prepare(scene, dtype, sim, engine)
    if devices > 1:
        sim, state = sharding.distribute(scene.config, sim, state, devices)
    args = (params, state, jnp.asarray(dt, dtype))
    run = CompiledRollout(sim, observe_time, 1, n_steps)
    return Forward(run.lower(*args).compile(), args, sim.backend, sim)


def timed_run(sim: Simulator, params, state, dt: float, n_steps: int,
              observe: Callable, n_samples: int, dtype) -> tuple[float, tuple, int]:
    """(seconds of the second call, (final state, observations), steps per sample)
    of a rollout of ``n_steps`` recording ``observe`` about ``n_samples`` times."""
    every = max(1, n_steps // n_samples)
    run = CompiledRollout(sim, observe, n_steps // every, every)
    timing = best_of(run, (params, state, jnp.asarray(dt, dtype)))
    return timing.seconds, timing.output, every
