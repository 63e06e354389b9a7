"""Setup time against N: what the first ``dshaft.run`` of a new scene costs beyond
its steps (the critical time step, the compiles, preparing the state), against a
1000-step run of the same scene.

Each row starts cold (``jax.clear_caches()`` and the time step's cache emptied, so
earlier sections' compiled programs do not count): the default ``fcc_block`` of
about N particles (bottom fixed, k = 1e7 N/m, d = 0.05 m) is built (``build_s``),
its critical time step computed (``time_step_s``; ``products``: the sparse
products it took, ``ended_by``: the bound or Lanczos' own convergence), then
``dshaft.run(scene, n_steps=S, sample_every=10)`` is called twice: the first call
less the second is the run's own setup (``run_setup_s``), the second over S the
time per step (``step_s``, sampling every 10 steps as a default 1000-step run
does). ``setup_s`` = time step + run setup; ``run_1000_s`` = setup + 1000 steps,
extrapolated from ``step_s``; ``setup_share`` = setup_s / run_1000_s.
``compiles``: the XLA compilations of the time step and the first call
(``jax.monitoring``), ``compile_s`` their seconds.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

import jax
import jax.monitoring

import dshaft
from dshaft.bench.timing import best_of
from dshaft.bench.workloads import cells_for
from dshaft.mechanics import timestep
from dshaft.mechanics.config import engine_params

QUICK_SIZES, SIZES = (4000,), (32000, 108000, 256000)
STEPS, QUICK_STEPS = 100, 20
_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class _Compiles:
    """Counts XLA compilations (and their seconds) while active."""

    def __init__(self):
        self.count, self.seconds, self.active = 0, 0.0, False
        jax.monitoring.register_event_duration_secs_listener(self._event)

    def _event(self, event, duration, **_):
        if self.active and event == _COMPILE_EVENT:
            self.count += 1
            self.seconds += duration


_COUNTER: list[_Compiles] = []


@contextlib.contextmanager
def counting_compiles():
    """``with counting_compiles() as c:`` counts the XLA compilations of the block
    in ``c.count`` (their seconds in ``c.seconds``)."""
    if not _COUNTER:  # (one listener for the process: listeners stay registered)
        _COUNTER.append(_Compiles())
    counter = _COUNTER[0]
    counter.count, counter.seconds, counter.active = 0, 0.0, True
    try:
        yield counter
    finally:
        counter.active = False


def _wall(fn):
    """(seconds, output) of one call of ``fn``, compilation included."""
    timing = best_of(fn, (), 1, warmup=False)
    return timing.seconds, timing.output


def setup_case(n_particles: int, steps: int) -> dict:
    """One row (see the module docstring) for the block closest to ``n_particles``."""
    jax.clear_caches()
    timestep._cached_step.cache_clear()
    build_s, scene = _wall(lambda: dshaft.scenes.fcc_block(cells=cells_for(n_particles)))
    config = scene.config
    with counting_compiles() as compiles:
        engine = engine_params(config, scene.params)
        ts_s, _ = _wall(lambda: timestep.critical_time_step(config, engine,
                                                            scene.state.velocity))
        info = {}  # (the same estimate again, compiled: how it ended)
        timestep.omega_max(config, engine, scene.state.velocity, info=info)
        first_s, _ = _wall(lambda: dshaft.run(scene, n_steps=steps,
                                              sample_every=10).final.state)
    second_s, res = _wall(lambda: dshaft.run(scene, n_steps=steps, sample_every=10))
    step_s = second_s / steps
    setup_s = ts_s + first_s - second_s
    run_1000 = setup_s + 1000 * step_s
    return {"particles": config.n_particles, "bonds": config.n_bonds,
            "path": res.summary["backend"], "build_s": build_s, "time_step_s": ts_s,
            "products": info.get("products"),
            "ended_by": "bound" if info.get("by_bound") else "lanczos",
            "run_setup_s": first_s - second_s, "setup_s": setup_s,
            "compiles": compiles.count, "compile_s": compiles.seconds,
            "step_s": step_s, "run_1000_s": run_1000, "setup_share": setup_s / run_1000}


def section(quick: bool, sizes: Sequence[int] | None = None,
            steps: int | None = None) -> dict:
    """The section's result: method and one row per size."""
    sizes = sizes or (QUICK_SIZES if quick else SIZES)
    steps = steps or (QUICK_STEPS if quick else STEPS)
    rows = [setup_case(n, steps) for n in sizes]
    return {"method": __doc__.split("\n\n", 1)[1].replace("\n", " ").strip()
            + f" S = {steps}.", "rows": rows}
