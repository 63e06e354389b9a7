"""One lattice across several devices: ``dshaft.run(scene, ..., devices=N)``.

The scene's arrays are laid out on a one-dimensional device mesh (axis ``"z"``) and
XLA's GSPMD partitioner splits the compiled rollout: the program is the same one a
single device runs, so the results agree with one device to round-off (the sums of
the energies and of the load work are reduced in another order), gradients
included. Where the layout is decided:

- the packed loop (a "100" lattice on the stencil path, ``backends.packed``): the
  time loop's [basis][component] ``(nx, ny, nz)`` arrays are split along z, each
  device holding a slab of ``nz / N`` cells; a ``with_sharding_constraint`` on the
  carry at the start and end of every step keeps them there, and the stencil's
  one-cell shifted reads become halo exchanges (collective-permutes of one
  ``(nx, ny)`` face per array). When ``nz`` is not a multiple of N the partitioner
  pads the last slab (GSPMD's uneven sharding); nothing is replicated.
- the flat loop (the generic bond law: shear springs, rotations, breakage) and the
  particle arrays of every state between samples: ``(N, ...)`` arrays are split
  along the particle axis. A ``fcc_block`` numbers its particles in lexicographic
  site order with x slowest, so these are x-slabs, not z-slabs; the generic law's
  gathers over bonds then read across slabs (the partitioner all-gathers what a
  bond needs). A particle count that is not a multiple of N is replicated on the
  way in (``device_put`` needs whole shards) and left to the partitioner inside.
- parameters and per-bond tables stay replicated (they are loop invariants).

Not supported yet (``InputError``): unbonded contacts (their neighbour list) and
thermal scenes. Several hosts: ``jax.distributed.initialize()`` before the first
run, then ``devices="all"`` (every process runs the same script; see README).
"""

from __future__ import annotations

import functools
import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from dshaft.errors import InputError
from dshaft.mechanics.backends.packed import PackedState

AXIS = "z"
_PACKED_FIELDS = ("displacement", "velocity", "force", "damping_force")


def device_count(devices) -> int:
    """The number of devices ``devices`` (an int or "all") asks for, checked
    against ``jax.devices()``."""
    available = len(jax.devices())
    if isinstance(devices, str):
        if devices != "all":
            raise InputError(f"devices={devices!r} must be a positive integer or 'all'")
        return available
    if isinstance(devices, bool) or int(devices) != devices:
        raise InputError(f"devices={devices!r} must be a positive integer or 'all'")
    n = int(devices)
    if n < 1 or n > available:
        platform = jax.devices()[0].platform
        hint = ("; on a CPU, set XLA_FLAGS=--xla_force_host_platform_device_count=N "
                "in the environment before jax is imported to get N host devices")
        raise InputError(
            f"devices={devices!r}: {available} {platform} device"
            f"{'s' if available != 1 else ''} exist (jax.devices()), so devices must be "
            f"1..{available} or 'all'" + hint)
    return n


def check_scene(config, backend, n: int) -> None:
    """Refuse a scene that the sharded run does not handle yet (n > 1)."""
    if n == 1:
        return
    if config.contact != "none":
        raise InputError(
            f"devices={n}: scenes with unbonded contacts (contact={config.contact!r}) "
            "do not run sharded yet; use devices=1")
    if not config.n_bonds:
        raise InputError(f"devices={n}: only bonded lattice scenes run sharded; this "
                         "one has no bonds; use devices=1")


@functools.lru_cache(maxsize=16)
def mesh(n: int) -> Mesh:
    """A one-axis mesh over the first ``n`` devices."""
    return Mesh(np.asarray(jax.devices()[:n]), (AXIS,))


def _spec(x, axis: int, n: int, uneven: bool) -> NamedSharding:
    shape = np.shape(x)
    dims = [None] * len(shape)
    if len(shape) > axis and (uneven or shape[axis] % n == 0) and shape[axis] >= n:
        dims[axis] = AXIS
    return NamedSharding(mesh(n), PartitionSpec(*dims))


def _particle_arrays(tree, n_particles: int, fn):
    """``fn(x)`` on every leaf with a leading axis of ``n_particles``."""
    return jax.tree_util.tree_map(
        lambda x: fn(x) if np.ndim(x) and np.shape(x)[0] == n_particles else x, tree)


def _constrain(state, n_particles: int, n: int):
    """The carry of a step, pinned to its layout."""
    if isinstance(state, PackedState):
        return state._replace(**{
            f: jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(
                x, _spec(x, 2, n, True)), getattr(state, f))
            for f in _PACKED_FIELDS if getattr(state, f) is not None})
    return _particle_arrays(state, n_particles, lambda x: jax.lax.with_sharding_constraint(
        x, _spec(x, 0, n, True)))


@functools.lru_cache(maxsize=32)
def simulator(sim, n_particles: int, n: int):
    """``sim`` with its step, pack and unpack pinned to the sharded layout (cached: equal
    requests share one compiled rollout)."""

    def step(params, s, dt):
        return _constrain(sim.step(params, _constrain(s, n_particles, n), dt),
                          n_particles, n)

    def pack(params, state):
        return _constrain(sim.pack(params, state), n_particles, n)

    def unpack(params, inner):
        return _constrain(sim.unpack(params, inner), n_particles, n)

    return sim._replace(step=step, pack=pack, unpack=unpack)


def place(state, n_particles: int, n: int):
    """A particle-layout state on the mesh: (N, ...) arrays split along the particle
    axis when N is a multiple of ``n``, everything else replicated."""
    rep = NamedSharding(mesh(n), PartitionSpec())

    def put(x):
        if x is None:
            return None
        if np.ndim(x) and np.shape(x)[0] == n_particles:
            return jax.device_put(x, _spec(x, 0, n, False))
        return jax.device_put(x, rep)

    return jax.tree_util.tree_map(put, state)


def replicate(params, n: int):
    """Parameters on every device of the mesh. (Placed before the initial force
    evaluation, so that the whole run, and its reverse pass, lives on the mesh.)"""
    rep = NamedSharding(mesh(n), PartitionSpec())
    return jax.tree_util.tree_map(lambda x: jax.device_put(x, rep), params)


def distribute(config, sim, state, n: int):
    """(simulator, state) of a run on ``n`` devices (n > 1): the simulator pinned
    to the sharded layout, the state placed on the mesh."""
    return simulator(sim, config.n_particles, n), place(state, config.n_particles, n)


def host_device_env(n: int, env=None) -> dict:
    """An environment for a subprocess with ``n`` CPU host devices (the count is
    fixed when jax initialises, so a different one needs a new process)."""
    env = dict(os.environ if env is None else env)
    flags = [f for f in env.get("XLA_FLAGS", "").split()
             if not f.startswith("--xla_force_host_platform_device_count")]
    env["XLA_FLAGS"] = " ".join(flags + [f"--xla_force_host_platform_device_count={n}"])
    env["JAX_PLATFORMS"] = "cpu"
    return env


def collectives(hlo_text: str) -> dict:
    """{op: (count, bytes)} of the collective ops in a compiled HLO module's text
    (``compiled.as_text()``): all-gather, all-reduce, collective-permute,
    all-to-all, reduce-scatter; bytes of each op's result shape(s)."""
    import re

    sizes = {"f64": 8, "f32": 4, "f16": 2, "bf16": 2, "s32": 4, "s64": 8, "u32": 4,
             "u8": 1, "s8": 1, "pred": 1, "u64": 8}
    ops = ("all-gather", "all-reduce", "collective-permute", "all-to-all",
           "reduce-scatter")
    out = {}
    pattern = re.compile(r"=\s*(\(?[^=]*?\)?)\s+(" + "|".join(ops) + r")(-start)?\(")
    for line in hlo_text.splitlines():
        m = pattern.search(line)
        if not m:
            continue
        nbytes = 0
        for dtype, dims in re.findall(r"(\w+)\[([\d,]*)\]", m.group(1)):
            count = int(np.prod([int(d) for d in dims.split(",") if d])) if dims else 1
            nbytes += sizes.get(dtype, 4) * count
        c, b = out.get(m.group(2), (0, 0))
        out[m.group(2)] = (c + 1, b + nbytes)
    return out
