"""Section 1, throughput: particle-steps per second of the bare rollout on both
kernels, and of ``dshaft.run`` itself with its defaults.

Bare rollout rows: the workload block (``workloads``) on the path
``make_simulator`` picks ("auto": the sub-lattice stencil and its packed loop) and
on the generic path (``kernel="generic"``), float32 and float64, compiled as
``dshaft.run`` compiles it, one observation at the end. ``dshaft.run`` rows (the
32k block, and 4k in --quick): the whole public call with its defaults (at most
100 samples, every energy term) and with ``sample_every=1``, which is what a new
user pays. The thermal node rates and installed packages' rates are sub-tables
registered in ``dshaft.bench.registry`` ("1.thermal", "1.calibration").
"""

from __future__ import annotations

from collections.abc import Sequence

import dshaft
from dshaft._util import DTYPES
from dshaft.bench.timing import best_of, memory_mb
from dshaft.bench.workloads import (
    DT,
    MASS,
    SPACING,
    STEPS,
    STIFFNESS,
    VELOCITY_STD,
    cells_for,
    forward,
    workload_block,
)

QUICK_SIZES, SIZES = (4000,), (4000, 32000, 256000)
# Where the dshaft.run rows are measured (--quick: its only size).
RUN_SIZES, QUICK_RUN_SIZES = (32000,), (4000,)


def _rates(n: int, bonds: int, steps: int, seconds: float) -> dict:
    return {"seconds": seconds, "particle_steps_per_s": n * steps / seconds,
            "bond_updates_per_s": bonds * steps / seconds}


def throughput_case(n_particles: int, dtype_name: str, kernel: str, steps: int,
                    repeats: int) -> dict:
    """One bare-rollout row: ``steps`` steps of the block closest to
    ``n_particles`` on ``kernel`` ("auto" or "generic"), best of ``repeats``."""
    scene = workload_block(cells_for(n_particles))
    fwd = forward(scene, DTYPES[dtype_name], steps, kernel)
    seconds = best_of(fwd.compiled, fwd.args, repeats).seconds
    n, b = scene.config.n_particles, scene.config.n_bonds
    return {"code": "rollout", "particles": n, "bonds": b, "dtype": dtype_name,
            "path": fwd.backend.describe(), "steps": steps,
            **_rates(n, b, steps, seconds), "memory_mb": memory_mb(fwd.compiled)}


def run_case(n_particles: int, dtype_name: str, steps: int, repeats: int,
             sample_every: int | None = None) -> dict:
    """One ``dshaft.run`` row: the whole call ``dshaft.run(scene, n_steps=steps,
    dt=DT, dtype=dtype_name)`` with every other argument at its default (or
    ``sample_every``), best of ``repeats`` after a warm-up call (compile
    excluded)."""
    scene = workload_block(cells_for(n_particles))
    kwargs = {} if sample_every is None else {"sample_every": sample_every}

    def call():
        res = dshaft.run(scene, n_steps=steps, dt=DT, dtype=dtype_name, **kwargs)
        return res, (res.times, res.receivers, res.energy, res.final.state)

    timing = best_of(call, (), repeats)
    res = timing.output[0]
    n, b = scene.config.n_particles, scene.config.n_bonds
    label = ("dshaft.run defaults" if sample_every is None
             else f"dshaft.run sample_every={sample_every}")
    return {"code": label, "particles": n, "bonds": b, "dtype": dtype_name,
            "path": res.summary["backend"], "steps": res.summary["n_steps"],
            "samples": res.summary["n_samples"],
            **_rates(n, b, res.summary["n_steps"], timing.seconds), "memory_mb": None}


def _plan(n: int, quick: bool) -> tuple[int, int]:
    """(steps, repeats) of a block size."""
    # Large blocks run fewer steps (the rate is per step) so that the generic
    # path at 256k still fits a CPU run; the row states its step count.
    steps = 200 if quick or n > 100_000 else STEPS
    repeats = 1 if quick else (2 if n > 100_000 else 4)
    return steps, repeats


def section(quick: bool, sizes: Sequence[int] | None = None) -> dict:
    """Section 1's result: method and rows (see the module docstring)."""
    sizes = sizes or (QUICK_SIZES if quick else SIZES)
    run_sizes = QUICK_RUN_SIZES + RUN_SIZES if quick else RUN_SIZES
    rows = []
    for n in sizes:
        steps, repeats = _plan(n, quick)
        for dtype_name in DTYPES:
            for kernel in ("generic", "auto"):
                rows.append(throughput_case(n, dtype_name, kernel, steps, repeats))
            if n in run_sizes:
                for every in (None, 1):
                    rows.append(run_case(n, dtype_name, steps, repeats, every))
    return {"method": _method(), "rows": rows}


def _method() -> str:
    return (
        f"bonded FCC block ('100', free), d={SPACING} m, k={STIFFNESS:g} N/m, "
        f"m={MASS} kg, random velocities std {VELOCITY_STD} m/s (zero momentum), "
        f"dt={DT:g} s, {STEPS} steps (200 in --quick and above 100k particles; see "
        "'steps'); 'rollout' rows: dshaft.rollout of the simulator "
        "dshaft.make_simulator picks (path = its backend; kernel='generic' for the "
        "generic rows) compiled as dshaft.run compiles it (one observation at the "
        "end), memory = XLA buffers of the compiled loop; 'dshaft.run' rows (32k, "
        "and 4k in --quick): the whole call dshaft.run(scene, n_steps, dt, dtype) "
        "with every other argument at its default (at most 100 samples, every "
        "energy term; 'samples' counts them with the initial one), or with "
        "sample_every=1, timed after a warm-up call (compile excluded); "
        "particle_steps_per_s = particles x steps / seconds of the call; best of 4 "
        "after a warm-up (2 above 100k, 1 in --quick)"
    )
