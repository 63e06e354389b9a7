"""Peer codes for the bench's same-run comparison: LAMMPS, jax-md and NumPy.

Each peer runs the same scene (positions, bonds, velocities, dt, steps) as dshaft
and returns its seconds, timed by the bench's one rule (``timing.best_of``), or a
string "skipped: ..." when the peer is not installed (``pip install .[bench]``).
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import sys
import tempfile

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.bench.timing import best_of
from dshaft.scene import Scene


def _bond_arrays(scene: Scene):
    cfg = scene.config
    return (np.asarray(cfg.bond_i), np.asarray(cfg.bond_j),
            np.linalg.norm(cfg.bond_vector, axis=1))


def numpy_peer(scene: Scene, steps: int, dt: float) -> float:
    """Seconds for ``steps`` velocity-Verlet steps of harmonic bonds in NumPy
    (absolute positions, float64, np.bincount accumulation), one run."""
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

    def run():
        nonlocal x, v, f
        for _ in range(steps):
            v += 0.5 * dt * f / m
            v *= free
            x += dt * v
            f = force(x)
            v += 0.5 * dt * f / m
            v *= free

    # The loop advances x and v in place: one timed run, no warm-up.
    return best_of(run, warmup=False).seconds


def jaxmd_peer(scene: Scene, steps: int, dt: float, dtype) -> float | str:
    """Seconds for ``steps`` of jax-md's ``simulate.nve`` with a bonded energy
    E = sum k/2 (|r_ij| - d)^2, a jitted ``fori_loop``, after a warm-up call."""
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
    mass = float(np.asarray(scene.params["mass"]))  # the scene's, as the other peers
    st = init(jax.random.PRNGKey(0), r0, mass=mass, kT=0.0)
    st = dataclasses.replace(st, momentum=jnp.asarray(scene.state.velocity, dtype) * mass)
    run = jax.jit(lambda s: jax.lax.fori_loop(0, steps, lambda _, x: apply(x), s))
    return best_of(run, (st,)).seconds


def _lammps_data(scene: Scene, path: str) -> None:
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


def preload_mpi() -> None:
    """The PyPI lammps wheel links libmpi.so.12, which the PyPI mpich wheel installs
    under sys.prefix/lib, outside the loader's path: load it globally first."""
    for name in ("libmpi.so.12", "libmpi.so"):
        path = os.path.join(sys.prefix, "lib", name)
        if os.path.exists(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError:
                continue
            return


def _lammps_setup(scene: Scene, data: str, dt: float) -> list[str]:
    """LAMMPS commands for the scene: units lj, bond_style harmonic K = k/2,
    pair_style zero (neighbour list built once), fix nve on the free atoms."""
    k = float(np.asarray(scene.params["kn"]))
    rest = float(np.linalg.norm(scene.config.bond_vector[0]))
    commands = [
        "units lj", "atom_style bond", "boundary f f f",
        "atom_modify map array sort 0 0.0", f"read_data {data}",
        "pair_style zero 0.01", "pair_coeff * *",
        "special_bonds lj/coul 1.0 1.0 1.0",
        "bond_style harmonic", f"bond_coeff 1 {0.5 * k:.10g} {rest:.10g}",
        "neighbor 0.0 bin", f"neigh_modify once yes binsize {rest:.6g}",
        f"comm_modify cutoff {2 * rest:.6g}", f"timestep {dt:.10g}",
    ]
    fixed = np.nonzero(np.asarray(scene.config.fixed))[0]
    if fixed.size:
        ids = " ".join(str(int(a) + 1) for a in fixed)
        commands += [f"group held id {ids}", "group moving subtract all held",
                     "fix 1 moving nve"]
    else:
        commands.append("fix 1 all nve")
    return commands + ["run 0"]


def lammps_peer(scene: Scene, steps: int, dt: float, repeats: int = 1) -> float | str:
    """Seconds of LAMMPS's ``run N pre no post no`` (1 rank) after a ``run 0``
    set-up, the best of ``repeats`` consecutive runs."""
    preload_mpi()
    try:
        from lammps import lammps
    except (ImportError, OSError) as exc:
        return f"skipped: the lammps package is not importable ({exc})"
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "block.data")
        _lammps_data(scene, data)
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        try:
            for cmd in _lammps_setup(scene, data, dt):
                lmp.command(cmd)
            # 'run 0' above is the set-up; each timed repeat is one more 'run N'.
            return best_of(lmp.command, (f"run {steps} pre no post no",), repeats,
                           warmup=False).seconds
        finally:
            lmp.close()
