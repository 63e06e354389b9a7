"""Section 2, peers in the same run: dshaft against LAMMPS, NumPy and jax-md on
the same scene, dt and steps, each code timed by ``timing.best_of``.

Cases: the 32k throughput block (4k in --quick), the 256k block (full run only:
where the working set leaves the cache) and the 100-ball chain (per-step
overhead). dshaft runs on the path ``make_simulator`` picks and on the generic
path, float32 and float64; a path that is the same for both requests (the chain
has no stencil) is measured once.
"""

from __future__ import annotations

from dshaft import scenes
from dshaft._util import DTYPES
from dshaft.bench import peers
from dshaft.bench.timing import best_of
from dshaft.bench.workloads import DT, STEPS, cells_for, forward, workload_block
from dshaft.mechanics import timestep
from dshaft.mechanics.simulator import make_simulator
from dshaft.scene import Scene

METHOD = (
    "same scene, dt and steps for every code ({steps} steps, 200 on the 256k "
    "block; NumPy runs a tenth of them on the blocks and is reported per "
    "step); LAMMPS: data file "
    "with the same atoms, bonds and velocities, units lj, bond_style harmonic "
    "K = k/2, pair_style zero (neighbour list built once), fix nve, timed "
    "around 'run N pre no post no' after a 'run 0' set-up, on one rank; dshaft "
    "(path = make_simulator's backend) and LAMMPS: best of 3 runs (1 in "
    "--quick); jax-md: simulate.nve with E = sum k/2 (|r_ij| - d)^2, jitted "
    "fori_loop; ratio = best dshaft rate / peer rate"
)


def _cases(quick: bool) -> list[tuple[str, Scene, float, int]]:
    """(name, scene, dt s, steps) of each case."""
    steps = 200 if quick else STEPS
    block = workload_block(cells_for(4000 if quick else 32000))
    chain = scenes.ball_chain(100, restitution=1.0)
    h_chain = timestep.critical_time_step(chain.config, chain.params)
    cases = [("FCC block", block, DT, steps), ("100-ball chain", chain,
                                               0.5 * h_chain, steps)]
    if not quick:
        cases.insert(1, ("FCC block 256k", workload_block(cells_for(256_000)), DT, 200))
    return cases


def dshaft_rows(name: str, scene: Scene, dt: float, n_steps: int,
                repeats: int) -> list[dict]:
    """dshaft's rows of a case: each distinct path, float32 and float64."""
    rows, seen = [], set()
    n_p = scene.config.n_particles
    for dtype_name, dtype in DTYPES.items():
        for kernel in ("auto", "generic"):
            path = make_simulator(scene.config, scene.params, kernel).backend
            label = f"dshaft {path.describe()} {dtype_name}"
            if label in seen:
                continue
            seen.add(label)
            fwd = forward(scene, dtype, n_steps, kernel, dt)
            sec = best_of(fwd.compiled, fwd.args, repeats).seconds
            rows.append({"case": name, "code": label, "seconds": sec,
                         "particle_steps_per_s": n_p * n_steps / sec})
    return rows


def peer_rows(name: str, scene: Scene, dt: float, n_steps: int, repeats: int,
              best: float) -> list[dict]:
    """The peers' rows of a case; ``best``: the best dshaft rate, for the ratio."""
    n_p = scene.config.n_particles
    np_steps = max(10, n_steps // 10) if n_p > 1000 else n_steps
    runs = [
        ("LAMMPS float64 1 rank", peers.lammps_peer, (scene, n_steps, dt, repeats),
         n_steps),
        ("NumPy float64", peers.numpy_peer, (scene, np_steps, dt), np_steps),
        ("jax-md nve float32", peers.jaxmd_peer,
         (scene, n_steps, dt, DTYPES["float32"]), n_steps),
        ("jax-md nve float64", peers.jaxmd_peer,
         (scene, n_steps, dt, DTYPES["float64"]), n_steps),
    ]
    rows = []
    for label, fn, fn_args, k_steps in runs:
        try:
            sec = fn(*fn_args)
        except Exception as exc:  # a failing peer is a row, not a failed section
            sec = f"failed: {type(exc).__name__}: {exc}"[:200]
        if isinstance(sec, str):
            rows.append({"case": name, "code": label, "note": sec})
            continue
        rate = n_p * k_steps / sec
        rows.append({"case": name, "code": label, "seconds": sec,
                     "particle_steps_per_s": rate,
                     "best_dshaft_over_peer": best / rate})
    return rows


def section(quick: bool) -> dict:
    """Section 2's result: method and rows (see the module docstring)."""
    # Best of 3 for dshaft and LAMMPS (the machine's speed wanders), 1 in --quick.
    repeats = 1 if quick else 3
    rows = []
    for name, scene, dt, n_steps in _cases(quick):
        mine = dshaft_rows(name, scene, dt, n_steps, repeats)
        best = max(r["particle_steps_per_s"] for r in mine)
        rows += mine + peer_rows(name, scene, dt, n_steps, repeats, best)
    return {"method": METHOD.format(steps=200 if quick else STEPS), "rows": rows}
