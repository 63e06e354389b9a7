"""Thermal benchmarks for ``dshaft bench`` (timings, never tests).

``thermal_benchmarks(quick)``: node-steps per second of the heat step, the wall time
of 7 days of curing of the default 1.2 m x 10 m shaft in soil at 5 cm spacing
(quarter model, ``dshaft.run`` end to end, compile included), and the ratio of the
diffrax integration to a plain ``lax.scan`` of the same map.
``thermal_accuracy(quick)``: slab T(L/2) at 24 h against its Fourier series for a
few time-step fractions. ``coupled_step_benchmark(quick)``: one thermal step of a
block, for the scene-specialisation table.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft.thermal import network
from dshaft.thermal import run as thermal_run

DAY = 86400.0


def _dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def _prepared(scene):
    dtype = _dtype()
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene.params)
    state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene.state)
    return params, network.device_geometry(scene.config, dtype), state


def _time_chunk(scene, method, n_samples, n_sub, dt, repeats=2):
    """Best wall time of one compiled chunk (after a warm-up call), s."""
    params, geom, state = _prepared(scene)
    probe = tuple(int(i) for i in thermal_run.probe_nodes(scene.config, None))
    fn = thermal_run.compiled_chunk(scene.config, probe, n_samples, n_sub, method)
    dt = jnp.asarray(dt, _dtype())
    jax.block_until_ready(fn(params, geom, state, state.time, dt))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(params, geom, state, state.time, dt))
        best = min(best, time.perf_counter() - start)
    return best


def thermal_benchmarks(quick: bool) -> list[dict]:
    spacing = 0.1 if quick else 0.05
    scene = dshaft.scenes.drilled_shaft(spacing=spacing)
    cfg = scene.config
    h_crit = network.critical_dt(cfg, scene.params)
    dt = 0.95 * h_crit
    n_samples, n_sub = (2, 10) if quick else (4, 10)
    steps = n_samples * n_sub
    sites = cfg.grid.node.size
    rows = []
    timings = {}
    for method in ("diffrax", "scan"):
        timings[method] = _time_chunk(scene, method, n_samples, n_sub, dt,
                                      repeats=1 if quick else 2)
    dtype = np.dtype(_dtype()).name
    rows.append({
        "name": "thermal_node_steps_per_s", "unit": "node-steps/s",
        "value": cfg.n_particles * steps / timings["diffrax"],
        "method": f"default shaft at {spacing} m ({cfg.n_particles} nodes, {sites} grid "
                  f"sites, quarter model), {steps} explicit steps through diffrax, "
                  f"{dtype}, best of repeats after warm-up"})
    rows.append({
        "name": "thermal_diffrax_over_scan", "unit": "ratio",
        "value": timings["diffrax"] / timings["scan"],
        "method": f"same map and sizes: diffrax Euler/StepTo/SaveAt(fn) "
                  f"{1e3 * timings['diffrax'] / steps:.2f} ms/step against lax.scan "
                  f"{1e3 * timings['scan'] / steps:.2f} ms/step"})
    duration = 7 * DAY if not quick else DAY
    start = time.perf_counter()
    full_scene = dshaft.scenes.drilled_shaft(spacing=0.05 if not quick else 0.1)
    res = dshaft.run(full_scene, duration=duration, sample_every=3600.0)
    wall = time.perf_counter() - start
    rows.append({
        "name": "thermal_shaft_7day_wall_s" if not quick else "thermal_shaft_1day_wall_s",
        "unit": "s", "value": wall,
        "method": f"dshaft.drilled_shaft(spacing={full_scene.config.grid.spacing}) "
                  f"(1.2 m x 10 m, soil 2 m around and below; quarter model, "
                  f"{full_scene.n_particles} nodes), {duration / DAY:.0f} days, "
                  f"{res.summary['n_steps']} steps of {res.dt:.0f} s, {dtype}; build, "
                  f"compile and run; peak {res.summary['peak_temperature']:.2f} C"})
    return rows


def thermal_accuracy(quick: bool) -> dict:
    """Slab T(L/2) at 24 h: relative error against the Fourier series per dt."""
    from dshaft.validation.thermal import slab_reference

    scene = dshaft.scenes.thermal_slab(spacing=0.04 if quick else 0.02)
    h_crit = network.critical_dt(scene.config, scene.params)
    ref = slab_reference(1.0, DAY)
    rows = []
    for fraction in (0.25, 0.5, 0.95):
        n = int(np.ceil(DAY / (fraction * h_crit)))
        res = dshaft.run(scene, duration=DAY, sample_every=DAY, dt=DAY / n)
        value = float(np.asarray(res.probes["temperature"])[-1, 0])
        rows.append({"dt_fraction": fraction, "dt_s": DAY / n,
                     "rel_error": abs(value - ref) / ref})
    return {"reference_K": ref, "rows": rows}


def coupled_step_benchmark(quick: bool) -> dict:
    """Milliseconds per thermal step of a periodic block of 4 x 10^3 nodes."""
    from dshaft.scenes.thermal import periodic_block

    cells = 5 if quick else 10
    scene = periodic_block(cells, 0.05, 2.0, 2.4e6, temperature_fn=lambda p: p[..., 0])
    h_crit = network.critical_dt(scene.config, scene.params)
    steps = 100 if quick else 500
    sec = _time_chunk(scene, "scan", 1, steps, 0.9 * h_crit, repeats=1 if quick else 2)
    return {"path": "thermal network (separate step)", "step_ms": 1e3 * sec / steps,
            "note": f"{4 * cells**3} nodes, lax.scan of the explicit heat map"}


def mesh_convergence(quick: bool = False) -> dict:
    """Spacing halved twice: slab T(L/2) at 24 h against the Fourier series, and the
    default shaft's 7-day peak temperature and max centre-to-surface difference."""
    from dshaft.validation.thermal import slab_reference

    ref = slab_reference(1.0, DAY)
    slab = []
    for spacing in (0.08, 0.04, 0.02):
        res = dshaft.run(dshaft.scenes.thermal_slab(spacing=spacing), duration=DAY,
                         sample_every=DAY / 4)
        value = float(np.asarray(res.probes["temperature"])[-1, 0])
        slab.append({"spacing": spacing, "T_mid_K": value,
                     "rel_error": abs(value - ref) / ref})
    shaft = []
    for spacing in ((0.4, 0.2, 0.1) if quick else (0.2, 0.1, 0.05)):
        start = time.perf_counter()
        res = dshaft.run(dshaft.scenes.drilled_shaft(spacing=spacing),
                         duration=7 * DAY, sample_every=3600.0)
        s = res.summary
        shaft.append({"spacing": spacing, "nodes": res.scene.n_particles,
                      "peak_C": s["peak_temperature"], "peak_h": s["peak_time"] / 3600,
                      "max_difference_C": s["max_difference"],
                      "difference_h": s["max_difference_time"] / 3600,
                      "wall_s": time.perf_counter() - start})
    return {"slab_reference_K": ref, "slab": slab, "shaft": shaft}
