"""Thermal benchmarks for ``dshaft bench`` (timings, never tests), float64 unless
told otherwise (the dtype is an argument, never read from the x64 flag).

``thermal_benchmarks(quick)`` (sub-table "1.thermal"): node-steps per second of the
heat step, the wall time of 7 days of curing of the default 1.2 m x 10 m shaft in
soil at 5 cm spacing (quarter model, ``dshaft.run`` end to end, compile included),
and the ratio of the diffrax integration to a plain ``lax.scan`` of the same map.
``thermal_accuracy(quick)`` (sub-table "3.thermal_slab"): slab T(L/2) at 24 h
against its Fourier series for a few time-step fractions.
``coupled_step_benchmark(quick)``: one thermal step of a block, for the
scene-specialisation table.
"""

from __future__ import annotations

import os
import time

import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft._util import cast
from dshaft.bench.timing import best_of
from dshaft.scene import Scene
from dshaft.scenes.thermal import periodic_block
from dshaft.thermal import run as thermal_run
from dshaft.thermal.config import device_geometry
from dshaft.thermal.step import critical_dt
from dshaft.validation.reference import slab_temperature

DAY = 86400.0
DTYPE = jnp.float64


def time_chunk(scene: Scene, method: str, n_samples: int, n_sub: int, dt: float,
               repeats: int = 2, dtype=DTYPE) -> float:
    """Best wall time (s) of one compiled chunk of ``n_samples * n_sub`` steps
    (``method`` "diffrax" or "scan"), after a warm-up call."""
    params, state = cast(scene.params, dtype), cast(scene.state, dtype)
    geom = device_geometry(scene.config, dtype)
    probe = tuple(int(i) for i in thermal_run.probe_nodes(scene.config, None))
    fn = thermal_run.compiled_chunk(scene.config, probe, n_samples, n_sub, method)
    args = (params, geom, state, state.time, jnp.asarray(dt, dtype))
    return best_of(fn, args, repeats).seconds


def _shaft_wall(quick: bool, dtype) -> dict:
    """The curing run of the default shaft, timed end to end (one call); the method
    names the time the scene's build took and the machine's load average (1 min)
    before and after (the CPU is shared)."""
    duration = DAY if quick else 7 * DAY
    spacing = 0.1 if quick else 0.05

    def run():
        start = time.perf_counter()
        scene = dshaft.scenes.drilled_shaft(spacing=spacing)
        built = time.perf_counter() - start
        return scene, built, dshaft.run(scene, duration=duration,
                                        sample_every=3600.0, dtype=dtype)

    load = os.getloadavg()[0]
    timing = best_of(run, warmup=False)
    scene, built, res = timing.output
    return {
        "name": "thermal_shaft_1day_wall_s" if quick else "thermal_shaft_7day_wall_s",
        "unit": "s", "value": timing.seconds,
        "method": f"dshaft.drilled_shaft(spacing={scene.config.grid.spacing}) "
                  f"(1.2 m x 10 m, soil 2 m around and below; quarter model, "
                  f"{scene.n_particles} nodes), {duration / DAY:.0f} days, "
                  f"{res.summary['n_steps']} steps of {res.dt:.0f} s, "
                  f"{np.dtype(dtype).name}; build ({built:.1f} s), compile and run; "
                  f"peak {res.summary['peak_temperature']:.2f} C; load average "
                  f"{load:.1f} before, {os.getloadavg()[0]:.1f} after"}


def thermal_benchmarks(quick: bool, dtype=DTYPE) -> list[dict]:
    """Node-steps/s of the heat step, diffrax against scan, and the shaft's wall
    time (see the module docstring)."""
    spacing = 0.1 if quick else 0.05
    scene = dshaft.scenes.drilled_shaft(spacing=spacing)
    cfg = scene.config
    dt = 0.95 * critical_dt(cfg, scene.params, dtype)
    n_samples, n_sub = (2, 10) if quick else (4, 10)
    steps = n_samples * n_sub
    timings = {method: time_chunk(scene, method, n_samples, n_sub, dt,
                                  1 if quick else 2, dtype)
               for method in ("diffrax", "scan")}
    name = np.dtype(dtype).name
    return [
        {"name": "thermal_node_steps_per_s", "unit": "node-steps/s",
         "value": cfg.n_particles * steps / timings["diffrax"],
         "method": f"default shaft at {spacing} m ({cfg.n_particles} nodes, "
                   f"{cfg.grid.node.size} grid sites, quarter model), {steps} "
                   f"explicit steps through diffrax, {name}, best of repeats after "
                   "warm-up"},
        {"name": "thermal_diffrax_over_scan", "unit": "ratio",
         "value": timings["diffrax"] / timings["scan"],
         "method": f"same map and sizes: diffrax Euler/StepTo/SaveAt(fn) "
                   f"{1e3 * timings['diffrax'] / steps:.2f} ms/step against lax.scan "
                   f"{1e3 * timings['scan'] / steps:.2f} ms/step"},
        _shaft_wall(quick, dtype),
    ]


def thermal_accuracy(quick: bool, dtype=DTYPE) -> dict:
    """Slab T(L/2) at 24 h: relative error against the Fourier series per dt."""
    scene = dshaft.scenes.thermal_slab(spacing=0.04 if quick else 0.02)
    h_crit = critical_dt(scene.config, scene.params, dtype)
    ref = slab_temperature(1.0, DAY)
    rows = []
    for fraction in (0.25, 0.5, 0.95):
        n = int(np.ceil(DAY / (fraction * h_crit)))
        res = dshaft.run(scene, duration=DAY, sample_every=DAY, dt=DAY / n,
                         dtype=dtype)
        value = float(np.asarray(res.probes["temperature"])[-1, 0])
        rows.append({"dt_fraction": fraction, "dt_s": DAY / n,
                     "rel_error": abs(value - ref) / ref})
    return {"reference_K": ref, "rows": rows}


def coupled_step_benchmark(quick: bool, dtype=DTYPE) -> dict:
    """Milliseconds per thermal step of a periodic block of 4 x 10^3 nodes."""
    cells = 5 if quick else 10
    scene = periodic_block(cells, 0.05, 2.0, 2.4e6, temperature_fn=lambda p: p[..., 0])
    h_crit = critical_dt(scene.config, scene.params, dtype)
    steps = 100 if quick else 500
    sec = time_chunk(scene, "scan", 1, steps, 0.9 * h_crit, 1 if quick else 2, dtype)
    return {"path": "thermal network (separate step)", "step_ms": 1e3 * sec / steps,
            "note": f"{4 * cells**3} nodes, lax.scan of the explicit heat map, "
                    f"{np.dtype(dtype).name}"}
