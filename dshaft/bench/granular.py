"""Section "granular": unbonded scenes at scale, the neighbour list's cost against N.

The workload is ``dshaft.scenes.granular_pack``: Hertz spheres (5 mm, glass-like,
restitution 0.9, normal force only) on a cubic grid pre-compressed so that every
sphere presses on its six grid neighbours (``gap`` = ``GAP``: 0.5 % overlap, no
jitter, one size), with random velocities, in float32: every listed contact
carries force from the first step. Per size N:

- ``build_s``: ``neighbors.allocate`` at the start (the host call a run makes:
  jax-md's cell list or all-pairs search, pruning, sizing), best of 2 after a
  warm-up; ``rebuild_s``: the jitted in-step rebuild, forced by a list whose
  last build looks a skin away; ``list_mb``: XLA's memory of that rebuild;
- ``step_s``: one step of the compiled rollout (``STEPS`` steps between rebuilds,
  as in a run whose spheres move less than half the skin), best of 2;
- ``lammps_step_s``: LAMMPS's ``pair_style granular`` (hertz/material,
  coeff_restitution damping, no tangential force, ``fix nve/sphere``, binned
  neighbour lists, one MPI rank) on the same spheres and time step, where the
  bench extra is installed.

The ``exponents`` table fits ``seconds ~ N^p`` to every row with N >=
``FIT_FROM`` (least squares in log-log): p near 1 is O(N). A size whose rebuild
XLA says needs more memory than the machine has is skipped with the figure.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import memory, neighbors, scenes
from dshaft.bench.peers import preload_mpi
from dshaft.bench.timing import best_of, memory_mb
from dshaft.bench.workloads import forward

QUICK_SIZES, SIZES = (512, 4096), (4096, 32768, 262144, 1000000)
FIT_FROM = 4096
STEPS = 20
DT = 1e-6  # s: a tenth of the spheres' Hertz contact time at 0.5 m/s
RADIUS, YOUNGS, POISSON, DENSITY, RESTITUTION = 0.005, 7e10, 0.22, 2650.0, 0.9
GAP = -0.0025  # pitch 2 r (1 + GAP): each grid pair overlaps by 0.5 % of a radius


def pack(n: int):
    """The granular pack with the cube of side closest to n^(1/3)."""
    side = max(2, round(n ** (1.0 / 3.0)))
    return scenes.granular_pack(cells=(side,) * 3, radius=RADIUS, gap=GAP, jitter=0.0,
                                polydispersity=0.0, youngs=YOUNGS,
                                poisson=POISSON, density=DENSITY,
                                restitution=RESTITUTION)


def size_row(n: int) -> dict:
    scene = pack(n)
    cfg = scene.config
    pos = np.asarray(cfg.reference, np.float32)
    row = {"particles": cfg.n_particles, "dtype": "float32"}
    alloc = best_of(neighbors.allocate, (cfg.radius, pos, 0, 0, jnp.float32), 2)
    nbrs = alloc.output
    row.update(build_s=alloc.seconds, cell_list=neighbors.uses_cells(nbrs),
               slots=neighbors.capacity(nbrs),
               contacts=int(np.sum(np.asarray(neighbors.partner_index(nbrs))
                                   < cfg.n_particles)) // 2)
    # A list whose last build looks far away: the update rebuilds it (at the same
    # positions, so the cells' occupancy and the table's width stay as allocated).
    _, skin = neighbors.contact_cutoff(cfg.radius)
    table = nbrs.table
    stale = nbrs._replace(table=dataclasses.replace(
        table, reference_position=table.reference_position + 4.0 * skin))
    moved = jnp.asarray(pos)
    rebuild = jax.jit(neighbors.update).lower(stale, moved).compile()
    row["list_mb"] = memory_mb(rebuild)
    need = 3.0 * (row["list_mb"] or 0.0) * 2**20  # the rebuild, the step's list, margin
    available = memory.host_available()
    if available is not None and need > available:
        row["skipped"] = (f"the rollout needs ~{memory.gib(need)} GiB, "
                          f"{memory.gib(available)} GiB available")
        return row
    timing = best_of(rebuild, (stale, moved), 2)
    assert not bool(neighbors.overflowed(timing.output)), "rebuild overflowed"
    row["rebuild_s"] = timing.seconds
    fwd = forward(scene, jnp.float32, STEPS, "auto", dt=DT)
    row["step_s"] = best_of(fwd.compiled, fwd.args, 2).seconds / STEPS
    row["step_mb"] = memory_mb(fwd.compiled)
    row["particle_steps_per_s"] = cfg.n_particles / row["step_s"]
    row["lammps_step_s"] = lammps_granular(scene, STEPS, DT)
    return row


def _lammps_data(scene, path: str) -> None:
    cfg = scene.config
    ref = np.asarray(cfg.reference)
    pad = 4.0 * float(np.max(cfg.radius))
    lo, hi = ref.min(0) - pad, ref.max(0) + pad
    mass = np.broadcast_to(np.asarray(scene.params["mass"]), (cfg.n_particles,))
    density = mass / (4.0 / 3.0 * np.pi * cfg.radius**3)
    vel = np.asarray(scene.state.velocity)
    lines = ["dshaft bench granular", "", f"{cfg.n_particles} atoms", "1 atom types", ""]
    lines += [f"{lo[k]:.10g} {hi[k]:.10g} {ax}lo {ax}hi" for k, ax in enumerate("xyz")]
    lines += ["", "Atoms # sphere", ""]
    lines += [f"{a + 1} 1 {2 * r:.12g} {d:.10g} {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}"
              for a, (r, d, p) in enumerate(zip(cfg.radius, density, ref))]
    lines += ["", "Velocities", ""]
    lines += [f"{a + 1} {w[0]:.12g} {w[1]:.12g} {w[2]:.12g} 0 0 0"
              for a, w in enumerate(vel)]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def lammps_granular(scene, steps: int, dt: float) -> float | str:
    """Seconds per step of LAMMPS's granular pair style on ``scene``'s spheres
    (best of 2 ``run N pre no post no`` after a ``run 0`` set-up)."""
    preload_mpi()
    try:
        from lammps import lammps
    except (ImportError, OSError) as exc:
        return f"skipped: the lammps package is not importable ({exc})"
    r_max = float(np.max(scene.config.radius))
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "pack.data")
        _lammps_data(scene, data)
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        try:
            if not lmp.has_package("GRANULAR"):
                return "skipped: this LAMMPS has no GRANULAR package"
            for cmd in [
                "units si", "atom_style sphere", "boundary m m m",
                "atom_modify map array", "comm_modify vel yes", f"read_data {data}",
                "pair_style granular",
                f"pair_coeff * * hertz/material {YOUNGS:.6g} {RESTITUTION} {POISSON} "
                "damping coeff_restitution tangential linear_nohistory 0.0 0.0",
                f"neighbor {0.5 * r_max:.6g} bin", "neigh_modify delay 0 every 1 check yes",
                "fix 1 all nve/sphere", f"timestep {dt:.10g}", "run 0",
            ]:
                lmp.command(cmd)
            return best_of(lmp.command, (f"run {steps} pre no post no",), 2,
                           warmup=False).seconds / steps
        finally:
            lmp.close()


def _exponent(rows: list, key: str) -> float | None:
    pts = [(r["particles"], r[key]) for r in rows
           if r["particles"] >= FIT_FROM and isinstance(r.get(key), float)]
    if len(pts) < 2:
        return None
    n, t = np.log(np.array(pts, float)).T
    return float(np.polyfit(n, t, 1)[0])


def section(quick: bool, sizes=None) -> dict:
    sizes = (QUICK_SIZES if quick else SIZES) if sizes is None else sizes
    rows = [size_row(int(n)) for n in sizes]
    fit = {key: _exponent(rows, key) for key in
           ("build_s", "rebuild_s", "step_s", "lammps_step_s")}
    return {"method": __doc__.split("\n\n")[1].replace("\n", " "), "rows": rows,
            "exponents": [{"figure": k, "exponent": v, "from_particles": FIT_FROM}
                          for k, v in fit.items()]}
