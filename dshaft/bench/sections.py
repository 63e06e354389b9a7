"""``dshaft bench``: throughput, peers, run time against error, gradient cost, and
scene specialisation, each section stating its method in the output.

Every number is measured in this run: wall-clock time of a compiled function after
one warm-up call (best of ``repeats``), with ``block_until_ready``. Memory is XLA's
buffer assignment for the compiled function (arguments + outputs + temporaries,
``Compiled.memory_analysis``), which is what the executable holds at its peak.
Peers (LAMMPS, jax-md) are optional (``pip install .[bench]``); a missing one is
reported as skipped.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import integrate, packed, scenes, stencil, timestep
from dshaft.rollout import rollout
from dshaft.simulate import prepare, simulator

# The workload: d = 0.1 m, k = 1e6 N/m, m = 1 kg, random velocities of std
# 0.1 m/s with zero net momentum, dt = 5e-5 s, 1000 steps.
SPACING, STIFFNESS, MASS, VELOCITY_STD, DT, STEPS = 0.1, 1e6, 1.0, 0.1, 5e-5, 1000
DTYPES = {"float32": jnp.float32, "float64": jnp.float64}
# --quick fits the exponent through two points: each step count is one more
# compile of the forward and the gradient (~10 s of a 2-minute budget).
GRADIENT_STEPS = {True: [30, 300], False: [1000, 10000, 100000]}


# --- helpers ---------------------------------------------------------------------


def _cells_for(n_particles: int) -> tuple[int, int, int]:
    c = max(1, round((n_particles / 4) ** (1 / 3)))
    return (c, c, c)


def workload_block(cells, seed: int = 0):
    """The bonded FCC block of the throughput workload (no fixed nodes, undamped)."""
    scene = scenes.fcc_block(cells=cells, spacing=SPACING, kn=STIFFNESS, fixed="none")
    scene = scene.with_params(mass=np.float64(MASS))
    rng = np.random.default_rng(seed)
    vel = rng.normal(0.0, VELOCITY_STD, scene.state.velocity.shape)
    vel -= vel.mean(0)
    return scene.with_state(scene.state._replace(velocity=vel))


def _memory_bytes(compiled) -> int | None:
    try:
        m = compiled.memory_analysis()
        return int(m.argument_size_in_bytes + m.output_size_in_bytes
                   + m.temp_size_in_bytes - m.alias_size_in_bytes)
    except Exception:  # not every backend reports it
        return None


def _time_compiled(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def _observe_time(params, state):
    return state.time


def forward_fn(config, n_steps: int, generic: bool = False):
    """jit(params, state, dt) -> (final state after ``n_steps`` velocity-Verlet steps,
    ...): ``dshaft.rollout`` with one observation at the end, as ``dshaft.run``
    compiles it (on the stencil path stepping the packed sub-lattice state), traced on
    the stencil path where it applies or, with ``generic``, on the generic path."""
    sim = integrate.make_step(config)
    stepper = packed.make_stepper(config, sim.step)

    def run(params, state, dt):
        return rollout(stepper, _observe_time, params, state, 1, n_steps, dt,
                       keep_inner=True)

    if generic:
        with stencil.disabled():
            return _compile(run, config, generic)
    return _compile(run, config, generic)


def _compile(run, config, generic):
    jitted = jax.jit(run)

    def lower(params, state, dt):
        if generic:
            with stencil.disabled():
                return jitted.lower(params, state, dt).compile()
        return jitted.lower(params, state, dt).compile()

    return lower


def _prepared(scene, dtype, generic=False):
    """Params and initial state in ``dtype`` (the init path does not affect timing)."""
    return prepare(scene, dtype)


def _fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def _table(rows, columns) -> str:
    cells = [[str(c) for c in columns]]
    cells += [[_fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(columns))]
    lines = ["  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# --- section 1: throughput -------------------------------------------------------


def throughput_case(n_particles: int, dtype_name: str, generic: bool, steps: int,
                    repeats: int) -> dict:
    scene = workload_block(_cells_for(n_particles))
    dtype = DTYPES[dtype_name]
    params, state = _prepared(scene, dtype, generic)
    dt = jnp.asarray(DT, dtype)
    compiled = forward_fn(scene.config, steps, generic)(params, state, dt)
    seconds = _time_compiled(compiled, (params, state, dt), repeats)
    n, b = scene.config.n_particles, scene.config.n_bonds
    used = "generic" if generic or not stencil.applicable(scene.config) else "stencil"
    return {
        "particles": n, "bonds": b, "dtype": dtype_name, "path": used, "steps": steps,
        "seconds": seconds, "particle_steps_per_s": n * steps / seconds,
        "bond_updates_per_s": b * steps / seconds,
        "memory_mb": (_memory_bytes(compiled) or 0) / 2**20 or None,
    }


def _optional(module: str, fn: str, quick: bool, what: str) -> dict:
    try:
        mod = __import__(module, fromlist=[fn])
        func = getattr(mod, fn)
    except (ImportError, AttributeError) as exc:
        return {"skipped": f"{what}: {module}.{fn} is not available ({exc})"}
    try:
        return {"results": func(quick)}
    except Exception as exc:  # report, do not hide, a failing sub-benchmark
        return {"failed": f"{what}: {type(exc).__name__}: {exc}"}


def section_throughput(quick: bool, sizes) -> dict:
    rows = []
    for n in sizes:
        # Large blocks run fewer steps (the rate is per step) so that the generic
        # path at 256k still fits a CPU run; the row states its step count.
        steps = 200 if quick or n > 100_000 else STEPS
        # This 2-core machine's speed wanders by tens of per cent from one second to
        # the next (noisy neighbours): the best of several runs is the stable figure.
        repeats = 1 if quick else (2 if n > 100_000 else 4)
        for dtype_name in DTYPES:
            for generic in (True, False):
                rows.append(throughput_case(n, dtype_name, generic, steps, repeats))
    return {
        "method": (
            f"bonded FCC block ('100', free), d={SPACING} m, k={STIFFNESS:g} N/m, "
            f"m={MASS} kg, random velocities std {VELOCITY_STD} m/s (zero momentum), "
            f"dt={DT:g} s, {STEPS} steps (200 in --quick and above 100k particles; see "
            "'steps') through dshaft.rollout compiled as dshaft.run compiles it (one "
            "observation at the end); best of 4 after a warm-up (2 above 100k, 1 in "
            "--quick); memory = XLA buffers of the compiled loop"
        ),
        "rows": rows,
        "thermal": _optional("dshaft.thermal.bench", "thermal_benchmarks", quick,
                             "thermal node-steps/s"),
        "calibration": _optional("calibration.bench", "calibration_benchmarks", quick,
                                 "calibration"),
    }


# --- section 2: peers ------------------------------------------------------------


def _bond_arrays(scene):
    cfg = scene.config
    return (np.asarray(cfg.bond_i), np.asarray(cfg.bond_j),
            np.linalg.norm(cfg.bond_vector, axis=1))


def numpy_peer(scene, steps: int, dt: float) -> float:
    """Seconds for ``steps`` velocity-Verlet steps of harmonic bonds in NumPy
    (absolute positions, float64, np.bincount accumulation)."""
    i, j, rest = _bond_arrays(scene)
    n = scene.config.n_particles
    k = float(np.asarray(scene.params["kn"]))
    m = float(np.asarray(scene.params["mass"]))
    free = ~np.asarray(scene.config.fixed)[:, None]
    x = np.asarray(scene.config.reference, float).copy()
    v = np.asarray(scene.state.velocity, float).copy() * free

    def force(x):
        sep = x[j] - x[i]
        dist = np.sqrt(np.einsum("bk,bk->b", sep, sep))
        f_i = (k * (dist - rest) / dist)[:, None] * sep
        out = np.empty_like(x)
        for c in range(3):
            out[:, c] = np.bincount(i, f_i[:, c], n) - np.bincount(j, f_i[:, c], n)
        return out

    f = force(x)
    t0 = time.perf_counter()
    for _ in range(steps):
        v += 0.5 * dt * f / m
        v *= free
        x += dt * v
        f = force(x)
        v += 0.5 * dt * f / m
        v *= free
    return time.perf_counter() - t0


def jaxmd_peer(scene, steps: int, dt: float, dtype) -> float | str:
    """Seconds for ``steps`` of jax-md's ``simulate.nve`` with a bonded energy."""
    try:
        from jax_md import simulate, space
    except ImportError as exc:
        return f"skipped: jax-md not importable ({exc})"
    i, j, rest = _bond_arrays(scene)
    k = float(np.asarray(scene.params["kn"]))
    _, shift = space.free()
    i_, j_ = jnp.asarray(i), jnp.asarray(j)
    rest_ = jnp.asarray(rest, dtype)

    def energy(r):
        sep = r[j_] - r[i_]
        dist = jnp.sqrt(jnp.sum(sep * sep, axis=1))
        return 0.5 * k * jnp.sum((dist - rest_) ** 2)

    init, apply = simulate.nve(energy, shift, dt=dt)
    r0 = jnp.asarray(scene.config.reference, dtype)
    st = init(jax.random.PRNGKey(0), r0, mass=1.0, kT=0.0)
    st = dataclasses.replace(
        st, momentum=jnp.asarray(scene.state.velocity, dtype) * float(MASS)
    )
    run = jax.jit(lambda s: jax.lax.fori_loop(0, steps, lambda _, x: apply(x), s))
    return _time_compiled(run, (st,), 1)


def _lammps_data(scene, path):
    cfg = scene.config
    ref = np.asarray(cfg.reference)
    lo, hi = ref.min(0) - 1.0, ref.max(0) + 1.0
    vel = np.asarray(scene.state.velocity)
    lines = ["dshaft bench", "", f"{cfg.n_particles} atoms", f"{cfg.n_bonds} bonds",
             "1 atom types", "1 bond types", ""]
    for k, ax in enumerate("xyz"):
        lines.append(f"{lo[k]:.10f} {hi[k]:.10f} {ax}lo {ax}hi")
    lines += ["", "Masses", "", f"1 {float(np.asarray(scene.params['mass'])):.10g}", "",
              "Atoms # bond", ""]
    lines += [f"{a + 1} 1 1 {p[0]:.12f} {p[1]:.12f} {p[2]:.12f}"
              for a, p in enumerate(ref)]
    lines += ["", "Velocities", ""]
    lines += [f"{a + 1} {w[0]:.12g} {w[1]:.12g} {w[2]:.12g}" for a, w in enumerate(vel)]
    lines += ["", "Bonds", ""]
    lines += [f"{b + 1} 1 {i + 1} {j + 1}"
              for b, (i, j) in enumerate(zip(cfg.bond_i, cfg.bond_j))]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _preload_mpi() -> None:
    """The PyPI lammps wheel links libmpi.so.12, which the PyPI mpich wheel installs
    under sys.prefix/lib, outside the loader's path: load it globally first."""
    import ctypes

    for name in ("libmpi.so.12", "libmpi.so"):
        path = os.path.join(sys.prefix, "lib", name)
        if os.path.exists(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError:
                continue
            return


def lammps_peer(scene, steps: int, dt: float, repeats: int = 1) -> float | str:
    """Seconds of LAMMPS's ``run`` (bond_style harmonic K = k/2, fix nve, 1 rank),
    the best of ``repeats`` consecutive runs."""
    _preload_mpi()
    try:
        from lammps import lammps
    except (ImportError, OSError) as exc:
        return f"skipped: the lammps package is not importable ({exc})"
    k = float(np.asarray(scene.params["kn"]))
    rest = float(np.linalg.norm(scene.config.bond_vector[0]))
    fixed = np.nonzero(np.asarray(scene.config.fixed))[0]
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "block.data")
        _lammps_data(scene, data)
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        try:
            for cmd in [
                "units lj", "atom_style bond", "boundary f f f",
                "atom_modify map array sort 0 0.0", f"read_data {data}",
                "pair_style zero 0.01", "pair_coeff * *",
                "special_bonds lj/coul 1.0 1.0 1.0",
                "bond_style harmonic", f"bond_coeff 1 {0.5 * k:.10g} {rest:.10g}",
                "neighbor 0.0 bin", f"neigh_modify once yes binsize {rest:.6g}",
                f"comm_modify cutoff {2 * rest:.6g}", f"timestep {dt:.10g}",
            ]:
                lmp.command(cmd)
            if fixed.size:
                ids = " ".join(str(int(a) + 1) for a in fixed)
                lmp.command(f"group held id {ids}")
                lmp.command("group moving subtract all held")
                lmp.command("fix 1 moving nve")
            else:
                lmp.command("fix 1 all nve")
            lmp.command("run 0")
            best = math.inf
            for _ in range(repeats):  # the same best-of rule as dshaft's rows
                t0 = time.perf_counter()
                lmp.command(f"run {steps} pre no post no")
                best = min(best, time.perf_counter() - t0)
            return best
        finally:
            lmp.close()


def section_peers(quick: bool) -> dict:
    rows = []
    n = 4000 if quick else 32000
    steps = 200 if quick else STEPS
    block = workload_block(_cells_for(n))
    chain = scenes.ball_chain(100, restitution=1.0)
    h_chain = timestep.critical_time_step(chain.config, chain.params)
    cases = [("FCC block", block, DT, steps), ("100-ball chain", chain,
                                               0.5 * h_chain, steps)]
    if not quick:
        # Where the working set leaves the cache: fewer steps (the rate is per step).
        cases.insert(1, ("FCC block 256k", workload_block(_cells_for(256_000)), DT, 200))
    for name, scene, dt, n_steps in cases:
        n_p = scene.config.n_particles
        # Best of 3 for dshaft and LAMMPS (the machine's speed wanders), 1 in --quick.
        repeats = 1 if quick else 3
        ref = {}
        for dtype_name in DTYPES:
            for generic in (False, True):
                dtype = DTYPES[dtype_name]
                params, state = _prepared(scene, dtype, generic)
                dt_ = jnp.asarray(dt, dtype)
                comp = forward_fn(scene.config, n_steps, generic)(params, state, dt_)
                sec = _time_compiled(comp, (params, state, dt_), repeats)
                path = ("generic" if generic or not stencil.applicable(scene.config)
                        else "stencil")
                label = f"dshaft {path} {dtype_name}"
                if label in ref:
                    continue
                ref[label] = n_p * n_steps / sec
                rows.append({"case": name, "code": label, "seconds": sec,
                             "particle_steps_per_s": ref[label]})
        best = max(ref.values())
        np_steps = max(10, n_steps // 10) if n_p > 1000 else n_steps
        peers = [
            ("LAMMPS float64 1 rank", lammps_peer, (scene, n_steps, dt, repeats),
             n_steps),
            ("NumPy float64", numpy_peer, (scene, np_steps, dt), np_steps),
            ("jax-md nve float32", jaxmd_peer, (scene, n_steps, dt, jnp.float32),
             n_steps),
            ("jax-md nve float64", jaxmd_peer, (scene, n_steps, dt, jnp.float64),
             n_steps),
        ]
        for label, fn, fn_args, k_steps in peers:
            try:
                sec = fn(*fn_args)
            except Exception as exc:
                sec = f"failed: {type(exc).__name__}: {exc}"[:200]
            if isinstance(sec, str):
                rows.append({"case": name, "code": label, "note": sec})
                continue
            rate = n_p * k_steps / sec
            rows.append({"case": name, "code": label, "seconds": sec,
                         "particle_steps_per_s": rate,
                         "best_dshaft_over_peer": best / rate})
    return {
        "method": (
            f"same scene, dt and steps for every code ({steps} steps, 200 on the 256k "
            "block; NumPy runs a tenth of them on the blocks and is reported per "
            "step); LAMMPS: data file "
            "with the same atoms, bonds and velocities, units lj, bond_style harmonic "
            "K = k/2, pair_style zero (neighbour list built once), fix nve, timed "
            "around 'run N pre no post no' after a 'run 0' set-up, on one rank; dshaft "
            "and LAMMPS: best of 3 runs (1 in --quick); "
            "jax-md: simulate.nve with E = sum k/2 (|r_ij| - d)^2, jitted fori_loop; "
            "ratio = best dshaft rate / peer rate"
        ),
        "rows": rows,
    }


# --- section 3: run time against error -------------------------------------------


def _timed_run(config, params, state, dt, n_steps, observe, n_samples, dtype):
    every = max(1, n_steps // n_samples)
    n_samples = n_steps // every
    step = simulator(config).stepper
    fn = jax.jit(lambda p, s, h: rollout(step, observe, p, s, n_samples, every, h,
                                         keep_inner=True))  # as dshaft.run does
    args = (params, state, jnp.asarray(dt, dtype))
    out = fn(*args)
    jax.block_until_ready(out)
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out[:2], every


def chain_exact(n, k, m, v_top, times):
    """Exact displacement of the undamped fixed-free chain after an impulse on the
    top ball: u(t) = V diag(sin(w t)/w) V^T v0, with K V = m V diag(w^2)."""
    free = n - 1
    stiff = np.zeros((free, free))
    for a in range(free):
        stiff[a, a] = 2 * k if a < free - 1 else k
        if a + 1 < free:
            stiff[a, a + 1] = stiff[a + 1, a] = -k
    w2, vec = np.linalg.eigh(stiff / m)
    w = np.sqrt(w2)
    v0 = np.zeros(free)
    v0[-1] = v_top
    coeff = vec.T @ v0
    return (np.sin(np.outer(times, w)) / w * coeff) @ vec.T  # (T, n-1)


def sweep_chain(safeties) -> list[dict]:
    scene = scenes.ball_chain(100, restitution=1.0)
    cfg = scene.config
    k, m = float(scene.params["kn"]), float(scene.params["mass"])
    h = timestep.critical_time_step(cfg, scene.params)
    duration = 2.0 * cfg.n_particles * math.sqrt(m / k)  # down and back once
    params, state = prepare(scene, jnp.float64)

    def observe(p, s):
        return s.time, s.displacement[1:, 2]

    rows = []
    for safety in safeties:
        dt = safety * h
        n_steps = int(round(duration / dt))
        sec, (_, (t, u)), _ = _timed_run(cfg, params, state, dt, n_steps, observe,
                                         200, jnp.float64)
        exact = chain_exact(cfg.n_particles, k, m, -1.0, np.asarray(t))
        err = float(np.max(np.abs(np.asarray(u) - exact)) / np.max(np.abs(exact)))
        rows.append({"safety": safety, "dt": dt, "steps": n_steps, "seconds": sec,
                     "error": err})
    return rows


def sweep_pwave(safeties, quick) -> list[dict]:
    """Period of the longest periodic [100] P-mode of a block: phase speed against
    PHYSICS.md's c_p = d sqrt(k/m) and against the lattice's own dispersion."""
    nx = 16 if quick else 32
    scene = scenes.fcc_block(cells=(nx, 2, 2), spacing=SPACING, kn=STIFFNESS,
                             fixed="none", periodic=(True, True, True))
    scene = scene.with_params(mass=np.float64(MASS))
    cfg = scene.config
    length = cfg.reference[:, 0].max() + cfg.reference[:, 0].min(initial=0) + (
        SPACING / math.sqrt(2))
    q = 2 * math.pi / length
    amp = 1e-4
    disp = np.zeros((cfg.n_particles, 3))
    disp[:, 0] = amp * np.sin(q * cfg.reference[:, 0])
    scene = scene.with_state(scene.state._replace(displacement=disp))
    h = timestep.critical_time_step(cfg, scene.params)
    c_theory = SPACING * math.sqrt(STIFFNESS / MASS)
    unit = SPACING / math.sqrt(2)
    c_lattice = math.sqrt(4 * STIFFNESS / MASS * (1 - math.cos(q * unit))) / q
    period = length / c_theory
    mode = jnp.asarray(np.sin(q * cfg.reference[:, 0]))
    params, state = prepare(scene, jnp.float64)

    def observe(p, s):
        return s.time, jnp.sum(s.displacement[:, 0] * mode)

    rows = []
    for safety in safeties:
        dt = safety * h
        n_steps = int(round(3.2 * period / dt))
        sec, (_, (t, a)), _ = _timed_run(cfg, params, state, dt, n_steps, observe,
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


def sweep_stack(quick) -> dict:
    import dshaft

    relax = getattr(dshaft, "relax", None)
    if relax is None:
        return {"skipped": "dshaft.relax is not available yet"}
    # Adaptive dynamic relaxation (the lead's dshaft.relax) to a residual tolerance.
    scene = scenes.ball_stack()
    p = scene.params
    m, k, g = float(p["mass"]), float(p["kn"]), float(p["gravity"])
    n = scene.config.n_particles
    # Exact static compression: the contact below ball a carries (n - a) m g.
    top = (n - 1) * 1.0 - sum((n - a) * m * g / k for a in range(1, n))
    rows = []
    for tol in ([1e-3, 1e-5] if quick else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]):
        try:
            t0 = time.perf_counter()
            out = relax(scene, method="adaptive", tol=tol)
            sec = time.perf_counter() - t0
        except Exception as exc:
            return {"failed": f"dshaft.relax(tol=...): {type(exc).__name__}: {exc}"}
        z = float(np.asarray(out.position)[n - 1, 2])
        rows.append({"tolerance": tol, "iterations": int(out.iterations),
                     "seconds": sec, "error": abs(z - top) / abs(top)})
    return {"rows": rows}


def _pareto(rows):
    front, best = [], math.inf
    for r in sorted(rows, key=lambda r: r["seconds"]):
        if r["error"] < best:
            front.append(r["safety"] if "safety" in r else r.get("tolerance"))
            best = r["error"]
    return front


def section_accuracy(quick: bool) -> dict:
    safeties = ([0.99, 0.5, 0.1] if quick
                else [0.99, 0.9, 0.7, 0.5, 0.35, 0.2, 0.1, 0.05, 0.025])
    out = {
        "method": (
            "float64; seconds = second call of the jitted rollout (compile excluded); "
            "chain: 100 balls, undamped, ball 0 fixed, top kicked at 1 m/s, error = "
            "max over 200 samples and all nodes of |u - u_exact| / max|u_exact| for "
            "one down-and-back traversal, u_exact from the eigenvectors of the chain "
            "stiffness matrix; P-wave: fully periodic FCC block, longest [100] "
            "P-mode, phase speed from the period (interpolated zero crossings over "
            "3 periods) against c_p = d sqrt(k/m) (PHYSICS.md 2) and against the "
            "lattice dispersion sqrt(4k/m (1 - cos(q a/2)))/q; stack: dshaft.relax "
            "top position against the exact static solution"
        ),
        "chain": sweep_chain(safeties),
        "pwave": sweep_pwave(safeties, quick),
        "stack": sweep_stack(quick),
    }
    out["thermal_slab"] = _optional("dshaft.thermal.bench", "thermal_accuracy", quick,
                                    "thermal slab against its Fourier series")
    for case in ("chain", "pwave"):
        out[f"{case}_pareto_safeties"] = _pareto(out[case])
    out["default"] = _default_note(out)
    return out


def _default_note(out) -> str:
    """What the sweeps say about ``dshaft.simulate.DEFAULT_SAFETY``."""
    from dshaft.simulate import DEFAULT_SAFETY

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


# --- section 4: gradient cost ----------------------------------------------------


def section_gradient(quick: bool) -> dict:
    scene = workload_block((5, 5, 10))  # 1000 particles
    cfg = scene.config
    params, state = prepare(scene, jnp.float64)
    step = simulator(cfg).stepper
    dt = jnp.asarray(DT, jnp.float64)
    rows = []
    for n_steps in GRADIENT_STEPS[quick]:
        def final(p, s, n=n_steps):
            s, _ = rollout(step, _observe_time, p, s, 1, n, dt)
            return jnp.sum(s.displacement**2)

        def loss(kn, s, n=n_steps):
            return final(dict(params, kn=kn), s, n)

        fwd = jax.jit(final).lower(params, state).compile()
        grad = jax.jit(jax.grad(loss)).lower(params["kn"], state).compile()
        t_f = _time_compiled(fwd, (params, state), 1)
        t_g = _time_compiled(grad, (params["kn"], state), 1)
        rows.append({"steps": n_steps, "forward_s": t_f, "grad_s": t_g,
                     "grad_over_forward": t_g / t_f,
                     "forward_memory_mb": (_memory_bytes(fwd) or 0) / 2**20,
                     "grad_memory_mb": (_memory_bytes(grad) or 0) / 2**20})
    steps = np.log([r["steps"] for r in rows])
    fit = {}
    for key in ("grad_s", "grad_memory_mb"):
        vals = np.array([r[key] for r in rows])
        ok = np.all(vals > 0)
        fit[key] = float(np.polyfit(steps, np.log(vals), 1)[0]) if ok else None
    extra = np.array([r["grad_memory_mb"] - r["forward_memory_mb"] for r in rows])
    fit["grad_extra_memory_mb"] = (float(np.polyfit(steps, np.log(extra), 1)[0])
                                   if np.all(extra > 0) else None)
    return {
        "method": (
            "1000-particle bonded block, float64, stencil path; loss = sum of squared "
            "final displacements, jax.grad with respect to kn through dshaft.rollout "
            "(jax.checkpoint on chunks of ~sqrt(steps)); memory = XLA buffers of the "
            "compiled function; exponent = slope of log(value) against log(steps)"
        ),
        "rows": rows,
        "exponents": fit,
    }


# --- section 5: scene specialisation ----------------------------------------------


def _spec_scenes(cells):
    base = dict(cells=cells, spacing=SPACING, kn=STIFFNESS, fixed="none")
    yield "bonded, nothing else (stencil)", scenes.fcc_block(**base), False
    yield "bonded, nothing else (generic)", scenes.fcc_block(**base), True
    yield "+ shear springs and rotation", scenes.fcc_block(**base, ks=3e5), False
    yield "+ friction (with shear, rotation)", scenes.fcc_block(
        **base, ks=3e5, friction=0.5), False
    yield "+ breakage", scenes.fcc_block(**base, eps_max=1e-3), False
    plain = scenes.fcc_block(**base)
    cfg = dataclasses.replace(plain.config, contact="linear")
    object.__setattr__(cfg, "_key", None)
    yield "+ unbonded linear contacts", dshaft_scene(cfg, plain), False


def dshaft_scene(config, scene):
    from dshaft.scene import Scene

    return Scene(config, scene.params, scene.state)


def section_specialisation(quick: bool) -> dict:
    cells = (5, 5, 5) if quick else (10, 10, 10)
    steps = 100 if quick else 500
    rows = []
    base = None
    for name, scene, generic in _spec_scenes(cells):
        rng = np.random.default_rng(0)
        vel = rng.normal(0, VELOCITY_STD, scene.state.velocity.shape)
        scene = scene.with_state(scene.state._replace(velocity=vel - vel.mean(0)))
        try:
            params, state = _prepared(scene, jnp.float32, generic)
            dt = jnp.asarray(DT, jnp.float32)
            comp = forward_fn(scene.config, steps, generic)(params, state, dt)
            sec = _time_compiled(comp, (params, state, dt), 1 if quick else 2)
        except Exception as exc:
            note = f"failed: {type(exc).__name__}: {exc}"[:160]
            rows.append({"scene": name, "note": note})
            continue
        per_step = sec / steps
        base = base or per_step
        path = ("generic" if generic or not stencil.applicable(scene.config)
                else "stencil")
        rows.append({"scene": name, "path": path, "step_ms": 1e3 * per_step,
                     "relative": per_step / base})
    thermal = _optional("dshaft.thermal.bench", "coupled_step_benchmark", quick,
                        "+ thermal")
    if "results" in thermal:
        rows.append({"scene": "+ thermal", **thermal["results"]})
    else:
        rows.append({"scene": "+ thermal", "note": next(iter(thermal.values()))})
    n = 4 * cells[0] * cells[1] * cells[2]
    return {
        "method": (
            f"FCC block of {n} particles, float32, {steps} steps in a jitted loop, "
            "one piece of physics switched on per row; relative = step time / the "
            "first row's"
        ),
        "rows": rows,
    }


# --- precision: float32 with displacement storage -------------------------------


def section_precision(quick: bool) -> dict:
    """1 % first arrival at the chain's bottom in float32 and float64, and the same
    chain integrated in float32 NumPy with absolute positions far from the origin."""
    scene = scenes.ball_chain(100, restitution=1.0)
    cfg = scene.config
    h = timestep.critical_time_step(cfg, scene.params)
    dt = 0.5 * h
    k, m = float(scene.params["kn"]), float(scene.params["mass"])
    duration = cfg.n_particles * math.sqrt(m / k) * 1.3
    n_steps = int(duration / dt)
    node = 5
    arrivals = {}
    for name, dtype in DTYPES.items():
        params, state = prepare(scene, dtype)

        def observe(p, s):
            return s.time, s.velocity[node, 2]

        _, (_, (t, v)), _ = _timed_run(cfg, params, state, dt, n_steps, observe,
                                       n_steps, dtype)
        arrivals[name] = _first_arrival(np.asarray(t, float), np.asarray(v, float))
    for offset in (0.0, 1000.0):
        t, v = _absolute_chain_f32(cfg.n_particles, k, m, dt, n_steps, node, offset)
        arrivals[f"float32 absolute, chain at z+{offset:g} m"] = _first_arrival(t, v)
    ref = arrivals["float64"]
    rows = [{"run": name, "arrival_s": a, "relative_to_float64": (a - ref) / ref}
            for name, a in arrivals.items()]
    return {"method": (
        f"100-ball undamped chain, dt = 0.5 h_crit, first time |v| of ball {node} "
        "exceeds 1 % of the impulse velocity; dshaft stores displacements from the "
        "reference; the 'absolute' rows integrate the same chain in NumPy float32 "
        "with absolute positions (offset along z)"), "rows": rows}


def _first_arrival(t, v, fraction=0.01):
    hit = np.nonzero(np.abs(v) >= fraction)[0]
    if hit.size == 0:
        return math.nan
    a = hit[0]
    if a == 0:
        return float(t[0])
    v0, v1 = abs(v[a - 1]), abs(v[a])
    return float(t[a - 1] + (t[a] - t[a - 1]) * (fraction - v0) / (v1 - v0))


def _absolute_chain_f32(n, k, m, dt, steps, node, offset):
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


# --- plots, output, entry point --------------------------------------------------


def _plots(results, directory):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(directory, exist_ok=True)
    acc = results.get("3", {})
    written = []
    for case in ("chain", "pwave"):
        rows = acc.get(case)
        if not rows:
            continue
        fig, ax = plt.subplots(figsize=(5, 4))
        sec = [r["seconds"] for r in rows]
        err = [r["error"] for r in rows]
        ax.loglog(sec, err, "o-")
        for r in rows:
            ax.annotate(f"{r['safety']:g}", (r["seconds"], r["error"]), fontsize=7)
        ax.set_xlabel("run time, s")
        ax.set_ylabel("relative error")
        ax.set_title(f"{case}: dt sweep (labels: dt / h_crit)")
        path = os.path.join(directory, f"pareto_{case}.png")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def _print_section(key, title, res):
    print(f"\n== {key}. {title} ==")
    if "skipped" in res:
        print("skipped:", res["skipped"])
        return
    if "method" in res:
        print("method:", res["method"])
    if "rows" in res:
        cols = list(dict.fromkeys(c for r in res["rows"] for c in r))
        print(_table(res["rows"], cols))
    for name, value in res.items():
        if name in ("method", "rows"):
            continue
        if isinstance(value, list) and value and isinstance(value[0], dict):
            print(f"-- {name}")
            cols = list(dict.fromkeys(c for r in value for c in r))
            print(_table(value, cols))
        elif isinstance(value, dict) and "rows" in value:
            print(f"-- {name}")
            cols = list(dict.fromkeys(c for r in value["rows"] for c in r))
            print(_table(value["rows"], cols))
        else:
            print(f"-- {name}: {value}")


SECTIONS = {
    "1": ("Throughput", lambda q, s: section_throughput(q, s)),
    "2": ("Peers in the same run", lambda q, s: section_peers(q)),
    "3": ("Run time against error", lambda q, s: section_accuracy(q)),
    "4": ("Gradient cost", lambda q, s: section_gradient(q)),
    "5": ("Scene specialisation", lambda q, s: section_specialisation(q)),
    "6": ("float32 accuracy (displacement storage)", lambda q, s: section_precision(q)),
}


def main(args) -> int:
    """Entry point of ``dshaft bench``; returns the exit status."""
    from dshaft.errors import InputError

    jax.config.update("jax_enable_x64", True)  # float32 runs cast their inputs
    quick = bool(getattr(args, "quick", False))
    wanted = getattr(args, "sections", None)
    keys = [k.strip() for k in wanted.split(",")] if wanted else list(SECTIONS)
    for k in keys:
        if k not in SECTIONS:
            raise InputError(
                f"--sections: unknown section {k!r}; use 1-{len(SECTIONS)}")
    sizes_arg = getattr(args, "sizes", None)
    try:
        sizes = ([int(float(s)) for s in sizes_arg.split(",")] if sizes_arg
                 else ([4000] if quick else [4000, 32000, 256000]))
    except ValueError:
        raise InputError(
            f"--sizes={sizes_arg!r} must be comma-separated integers") from None
    if any(s < 4 for s in sizes):
        raise InputError("--sizes: each particle count must be >= 4")
    results = {"device": str(jax.devices()[0]), "quick": quick}
    t_start = time.perf_counter()
    for k in keys:
        title, fn = SECTIONS[k]
        t0 = time.perf_counter()
        try:
            res = fn(quick, sizes)
        except Exception as exc:  # one failing section must not hide the others
            res = {"failed": f"{type(exc).__name__}: {exc}"}
        res["section_seconds"] = time.perf_counter() - t0
        results[k] = res
        if not getattr(args, "json", False):
            _print_section(k, title, res)
            sys.stdout.flush()
    results["total_seconds"] = time.perf_counter() - t_start
    if getattr(args, "plots", None):
        results["plots"] = _plots(results, args.plots)
    if getattr(args, "json", False):
        print(json.dumps(results, indent=1, default=str))
    else:
        print(f"\ntotal {results['total_seconds']:.1f} s on {results['device']}")
    failed = [k for k in keys if "failed" in results[k]]
    return 1 if failed else 0
