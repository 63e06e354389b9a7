"""Section 3, run time against error: dt sweeps of the chain and of a P-wave, and
dynamic relaxation's tolerance sweep, each against an analytic reference
(``dshaft.validation.reference``); the thermal slab is the sub-table
"3.thermal_slab" (``dshaft.bench.thermal``).

Each sweep row is (dt or tolerance, seconds, error), float64, seconds = the second
call of the compiled rollout (compile excluded). The Pareto fronts and a note on
``DEFAULT_SAFETY`` summarise them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft import scenes
from dshaft.bench.timing import best_of
from dshaft.bench.workloads import MASS, SPACING, STIFFNESS, timed_run
from dshaft.mechanics import timestep
from dshaft.mechanics.driver import DEFAULT_SAFETY, prepare
from dshaft.mechanics.simulator import make_simulator
from dshaft.validation.reference import (
    chain_displacement,
    p_wave_speed_100,
    stack_static_top,
)

METHOD = (
    "float64; seconds = second call of the jitted rollout (compile excluded); "
    "chain: 100 balls, undamped, ball 0 fixed, top kicked at 1 m/s, error = "
    "max over 200 samples and all nodes of |u - u_exact| / max|u_exact| for "
    "one down-and-back traversal, u_exact from the eigenvectors of the chain "
    "stiffness matrix; P-wave: fully periodic FCC block, longest [100] "
    "P-mode, phase speed from the period (interpolated zero crossings over "
    "3 periods) against c_p = d sqrt(k/m) (PHYSICS.md 2) and against the "
    "lattice dispersion sqrt(4k/m (1 - cos(q a/2)))/q; stack: dshaft.relax "
    "top position against the exact static solution"
)


def sweep_chain(safeties: Sequence[float]) -> list[dict]:
    """The 100-ball chain's displacement error per dt / h_crit."""
    scene = scenes.ball_chain(100, restitution=1.0)
    cfg = scene.config
    n = cfg.n_particles
    k, m = float(scene.params["kn"]), float(scene.params["mass"])
    h = timestep.critical_time_step(cfg, scene.params)
    duration = 2.0 * n * math.sqrt(m / k)  # down and back once
    sim = make_simulator(cfg, scene.params)
    params, state = prepare(scene, jnp.float64, sim)

    def observe(p, s):
        return s.time, s.displacement[1:, 2]

    rows = []
    for safety in safeties:
        dt = safety * h
        n_steps = int(round(duration / dt))
        sec, (_, (t, u)), _ = timed_run(sim, params, state, dt, n_steps, observe,
                                        200, jnp.float64)
        exact = chain_displacement(n, k, m, 1.0, np.asarray(t), range(1, n))
        err = float(np.max(np.abs(np.asarray(u) - exact)) / np.max(np.abs(exact)))
        rows.append({"safety": safety, "dt": dt, "steps": n_steps, "seconds": sec,
                     "error": err})
    return rows


def _pwave_scene(quick: bool):
    """The periodic block with its longest [100] P-mode: (scene, length m, q rad/m)."""
    nx = 16 if quick else 32
    scene = scenes.fcc_block(cells=(nx, 2, 2), spacing=SPACING, kn=STIFFNESS,
                             fixed="none", periodic=(True, True, True))
    scene = scene.with_params(mass=np.float64(MASS))
    ref = scene.config.reference
    length = ref[:, 0].max() + ref[:, 0].min(initial=0) + SPACING / math.sqrt(2)
    q = 2 * math.pi / length
    disp = np.zeros((scene.config.n_particles, 3))
    disp[:, 0] = 1e-4 * np.sin(q * ref[:, 0])
    return scene.with_state(scene.state._replace(displacement=disp)), length, q


def sweep_pwave(safeties: Sequence[float], quick: bool) -> list[dict]:
    """Period of the longest periodic [100] P-mode of a block: phase speed against
    PHYSICS.md's c_p = d sqrt(k/m) and against the lattice's own dispersion."""
    scene, length, q = _pwave_scene(quick)
    cfg = scene.config
    h = timestep.critical_time_step(cfg, scene.params)
    c_theory = p_wave_speed_100(SPACING, STIFFNESS, MASS)
    unit = SPACING / math.sqrt(2)
    c_lattice = math.sqrt(4 * STIFFNESS / MASS * (1 - math.cos(q * unit))) / q
    period = length / c_theory
    mode = jnp.asarray(np.sin(q * cfg.reference[:, 0]))
    sim = make_simulator(cfg, scene.params)
    params, state = prepare(scene, jnp.float64, sim)

    def observe(p, s):
        return s.time, jnp.sum(s.displacement[:, 0] * mode)

    rows = []
    for safety in safeties:
        dt = safety * h
        n_steps = int(round(3.2 * period / dt))
        sec, (_, (t, a)), _ = timed_run(sim, params, state, dt, n_steps, observe,
                                        400, jnp.float64)
        t, a = np.asarray(t), np.asarray(a)
        down = np.nonzero((a[:-1] > 0) & (a[1:] <= 0))[0]
        cross = t[down] + (t[down + 1] - t[down]) * a[down] / (a[down] - a[down + 1])
        measured = float(np.mean(np.diff(cross))) if cross.size > 1 else math.nan
        c = length / measured
        rows.append({"safety": safety, "dt": dt, "steps": n_steps, "seconds": sec,
                     "error": abs(c - c_theory) / c_theory,
                     "error_vs_dispersion": abs(c - c_lattice) / c_lattice})
    return rows


def sweep_stack(quick: bool) -> dict:
    """Adaptive dynamic relaxation (``dshaft.relax``) of the 9-ball stack to each
    residual tolerance: iterations, seconds (one call, compile included) and the
    top ball's error against the exact static solution."""
    scene = scenes.ball_stack()
    p = scene.params
    n = scene.config.n_particles
    top = stack_static_top(n, 1.0, float(p["mass"]), float(p["kn"]),
                           float(p["gravity"]))
    rows = []
    for tol in ([1e-3, 1e-5] if quick else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]):
        try:
            timing = best_of(lambda t=tol: dshaft.relax(scene, method="adaptive",
                                                         tol=t), warmup=False)
        except Exception as exc:
            return {"failed": f"dshaft.relax(tol=...): {type(exc).__name__}: {exc}"}
        out = timing.output
        z = float(np.asarray(out.position)[n - 1, 2])
        rows.append({"tolerance": tol, "iterations": int(out.iterations),
                     "seconds": timing.seconds, "error": abs(z - top) / abs(top)})
    return {"rows": rows}


def _pareto(rows: list[dict]) -> list[float]:
    front, best = [], math.inf
    for r in sorted(rows, key=lambda r: r["seconds"]):
        if r["error"] < best:
            front.append(r["safety"] if "safety" in r else r.get("tolerance"))
            best = r["error"]
    return front


def default_note(out: dict) -> str:
    """What the sweeps say about ``dshaft.mechanics.driver.DEFAULT_SAFETY``."""
    notes = [f"DEFAULT_SAFETY = {DEFAULT_SAFETY:g} of the critical step"]
    for case in ("chain", "pwave"):
        rows = {r["safety"]: r for r in out[case]}
        at = min(rows, key=lambda s: abs(s - DEFAULT_SAFETY))
        notes.append(f"{case}: at {at:g} error {rows[at]['error']:.2g} in "
                     f"{rows[at]['seconds']:.3g} s")
        for target in (1e-1, 1e-2, 1e-3):
            ok = [s for s, r in rows.items() if r["error"] <= target]
            best = f"{max(ok):g}" if ok else "none swept"
            notes.append(f"{case}: largest dt/h_crit with error <= {target:g}: {best}")
    return "; ".join(notes)


def section(quick: bool) -> dict:
    """Section 3's result (see the module docstring)."""
    safeties = ([0.99, 0.5, 0.1] if quick
                else [0.99, 0.9, 0.7, 0.5, 0.35, 0.2, 0.1, 0.05, 0.025])
    out = {"method": METHOD, "chain": sweep_chain(safeties),
           "pwave": sweep_pwave(safeties, quick), "stack": sweep_stack(quick)}
    for case in ("chain", "pwave"):
        out[f"{case}_pareto_safeties"] = _pareto(out[case])
    out["default"] = default_note(out)
    return out
