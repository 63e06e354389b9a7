"""Section "sharding": one lattice split along z over 1, 2 and 4 devices.

The workload is the throughput block (``workloads.workload_block``: a bonded FCC
'100' block, d = 0.1 m, k = 1e6 N/m, m = 1 kg, random velocities, float64, dt =
5e-5 s) on the stencil's packed loop, run through ``dshaft.mechanics.sharding`` as
``dshaft.run(devices=N)`` runs it. The device count is fixed when jax starts, so
the section runs in a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
(``python -m dshaft.bench.sharding scaling``). Strong scaling: one block on 1, 2, 4
devices; weak scaling: the block stacked N times along z on N devices. Per row:
``step_s`` (seconds per step of the compiled rollout, best of 2 after a warm-up),
``speedup`` (strong: t1 / tN) or ``efficiency`` (weak: t1 / tN), and the
communication of one step, read from the compiled step's HLO (``compiled.as_text()``):
the number of collective ops and the bytes they move (``comm_ops``, ``comm_kb``,
result shapes summed over the ops: collective-permutes are the halo exchanges of
the stencil's shifted reads). ``max_diff``: the largest difference of the final
displacement from one device's (m). On a CPU the host devices share the machine's
cores (two here) and synchronise through threads: the rows show correctness and
communication volume, not speed. Where the bench process itself sees 4 or more
GPUs, the subprocess runs on them instead (no host-device flag).

The ``agree`` and ``grad`` commands of the same module are the test suite's
checks (``tests/test_sharding.py``): they print, as JSON, the largest differences
between runs on 1, 2 and 4 devices of receivers, final state, energies and a
gradient.
"""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.bench.timing import best_of
from dshaft.bench.workloads import DT, forward, workload_block

DEVICES = (1, 2, 4)
QUICK_CELLS, CELLS = (4, 4, 8), (16, 16, 32)
QUICK_STEPS, STEPS = 20, 100


def _sharded_forward(scene, n: int, n_steps: int):
    """(compiled rollout, its args, compiled single step's HLO text) on ``n``
    devices, laid out as ``dshaft.run(devices=n)`` lays it out."""
    fwd = forward(scene, jnp.float64, n_steps, dt=DT, devices=n)
    params, state, dt = fwd.args
    inner = jax.jit(fwd.sim.pack)(params, state)
    step_hlo = jax.jit(fwd.sim.step).lower(params, inner, dt).compile().as_text()
    return fwd.compiled, fwd.args, step_hlo


def scaling(quick: bool) -> list[dict]:
    """The strong and weak scaling rows (run with 4 host devices)."""
    from dshaft.mechanics import sharding

    cells = QUICK_CELLS if quick else CELLS
    steps = QUICK_STEPS if quick else STEPS
    rows = []
    one = None  # (the one-device case is the same in both tables)
    for mode in ("strong", "weak"):
        for n in DEVICES:
            c = cells if mode == "strong" else (cells[0], cells[1], cells[2] * n)
            scene = workload_block(c)
            if n == 1 and one is not None:
                timing, hlo = one
            else:
                compiled, args, hlo = _sharded_forward(scene, n, steps)
                timing = best_of(compiled, args, 1 if quick else 2)
            disp = np.asarray(timing.output[0].displacement)
            if n == 1:
                one, base, reference = (timing, hlo), timing.seconds, disp
            comm = sharding.collectives(hlo)
            row = {"scaling": mode, "devices": n, "particles": scene.config.n_particles,
                   "cells": "x".join(map(str, c)), "steps": steps,
                   "step_s": timing.seconds / steps,
                   "comm_ops": sum(k for k, _ in comm.values()),
                   "comm_kb": sum(b for _, b in comm.values()) / 1024.0,
                   "collectives": ", ".join(f"{op} x{k}" for op, (k, _) in sorted(
                       comm.items())) or "none"}
            if mode == "strong":
                row["speedup"] = base / timing.seconds
                row["max_diff"] = float(np.max(np.abs(disp - reference)))
            else:
                row["efficiency"] = base / timing.seconds
            rows.append(row)
    return rows


def _block(cells, kernel_scene: str):
    """The checks' block: random velocities, damped, fixed bottom; a "generic"
    block has shear springs (the generic bond law on the flat loop)."""
    from dshaft import scenes
    from dshaft.bench.workloads import with_random_velocity

    scene = scenes.fcc_block(cells=cells, spacing=0.1, kn=1e6, restitution=0.8,
                             ks=2e5 if kernel_scene == "generic" else 0.0)
    return with_random_velocity(scene, seed=1)


def agree(cells=(8, 8, 8), steps: int = 200, kernel_scene: str = "stencil") -> dict:
    """{devices: {quantity: largest |difference| from one device}} of a run."""
    import dshaft

    scene = _block(cells, kernel_scene)
    n_p = scene.n_particles
    receivers = {"velocity": [0, n_p // 3, n_p - 1], "force": [1, n_p // 2],
                 "displacement": [n_p // 5]}
    out, ref = {}, None
    for n in DEVICES:
        r = dshaft.run(scene, n_steps=steps, dt=5e-5, receivers=receivers, devices=n)
        fields = {f"receivers.{q}": np.asarray(v) for q, v in r.receivers.items()}
        fields.update({f"energy.{q}": np.asarray(v) for q, v in r.energy.items()})
        fields.update({"final.displacement": np.asarray(r.final.displacement),
                       "final.velocity": np.asarray(r.final.velocity),
                       "final.force": np.asarray(r.final.state.force)})
        if ref is None:
            ref = fields
            out["backend"] = r.summary["backend"]
            out["scale"] = {k: float(np.max(np.abs(v))) for k, v in fields.items()}
            continue
        out[n] = {k: float(np.max(np.abs(v - ref[k]))) for k, v in fields.items()}
    return out


def grad(cells=(2, 2, 4), steps: int = 40, kernel_scene: str = "generic") -> dict:
    """{devices: (loss, d loss / d kn)} of a loaded block's run."""
    import dshaft
    from dshaft import scenes

    scene = scenes.fcc_block(cells=cells, spacing=0.1, kn=1e6, restitution=0.8,
                             ks=2e5 if kernel_scene == "generic" else 0.0)
    scene = scenes.with_load(scene, "half_sine", "top", direction=(0, 0, -1),
                             amplitude=1.0, duration=2e-3)
    out = {}
    for n in DEVICES:
        def loss(kn, n=n):
            r = dshaft.run(scene.with_params(kn=kn), n_steps=steps, dt=5e-5,
                           receivers={"velocity": [0, scene.n_particles - 1]},
                           sample_every=steps // 2, devices=n, energy=False)
            return (jnp.sum(r.receivers["velocity"] ** 2)
                    + jnp.sum(r.final.displacement ** 2))

        value, slope = jax.value_and_grad(loss)(1e6)
        out[n] = (float(value), float(slope))
    return out


def run_with_devices(command: list[str], n: int = max(DEVICES), timeout=None,
                     host: bool = True) -> dict:
    """``python -m dshaft.bench.sharding COMMAND...`` with ``n`` host devices (or,
    ``host=False``, the devices this environment has); its JSON output."""
    import os

    from dshaft.mechanics.sharding import host_device_env

    env = host_device_env(n) if host else dict(os.environ)
    env["JAX_ENABLE_X64"] = "1"  # (the checks and the rows are float64)
    proc = subprocess.run([sys.executable, "-m", "dshaft.bench.sharding", *command],
                          env=env, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"dshaft.bench.sharding {' '.join(command)} failed "
                           f"(exit {proc.returncode}):\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def section(quick: bool) -> dict:
    accelerators = [d for d in jax.devices() if d.platform != "cpu"]
    rows = run_with_devices(["scaling"] + (["--quick"] if quick else []),
                            host=len(accelerators) < max(DEVICES))
    return {"method": __doc__.split("\n\n")[1].replace("\n", " "), "rows": rows,
            "platform": jax.devices()[0].platform if len(accelerators) >= max(DEVICES)
            else "cpu host devices"}


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    command, rest = argv[0], argv[1:]
    if command == "scaling":
        result = scaling("--quick" in rest)
    elif command in ("agree", "grad"):
        kwargs = json.loads(rest[0]) if rest else {}
        if "cells" in kwargs:
            kwargs["cells"] = tuple(kwargs["cells"])
        result = (agree if command == "agree" else grad)(**kwargs)
    else:
        raise SystemExit(f"unknown command {command!r}: scaling, agree or grad")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
