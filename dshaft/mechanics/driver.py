"""The mechanics run: a scene forward in time, recording receivers and energies.

``run_mechanics`` (what ``dshaft.run`` calls for a ``MechConfig``) splits the run on
the host into chunks of compiled ``rollout`` calls of the scene's ``Simulator``.
Between chunks it checks, on concrete values (also under ``jax.grad``), that
nothing became NaN/Inf and that the neighbour list did not overflow; an overflowed
chunk is re-run from its start with a larger list, so results are identical to a
run allocated large from the start. A run that blows up raises ``SimulationError``
naming the step, the particle and the quantity, with the samples recorded before it
in ``error.partial``; Ctrl-C returns (or saves) what was recorded so far, flagged
``interrupted``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks, memory, neighbors
from dshaft import snapshots as snapshot_io
from dshaft._util import cast, concrete, working_dtype
from dshaft.contacts.unbonded import grow, init_contacts
from dshaft.errors import InputError, SimulationError
from dshaft.mechanics import energy, sharding, timestep
from dshaft.mechanics import loads as ld
from dshaft.mechanics.config import MechState, engine_params, position
from dshaft.mechanics.simulator import Simulator, make_simulator
from dshaft.mechanics.terms import check_params
from dshaft.result import FinalState, HostLoop, Result
from dshaft.rollout import compiled_rollout
from dshaft.scene import Scene

# Default fraction of the critical time step; chosen from the dt sweeps in
# ``dshaft bench`` (run time against error), see README.
DEFAULT_SAFETY = 0.1
# With ``sample_every=None`` a run records at most this many samples.
DEFAULT_SAMPLES = 100
RECEIVER_QUANTITIES = ("position", "displacement", "velocity", "acceleration", "force")
RUN_ARGUMENTS = ("duration", "n_steps", "dt", "receivers", "sample_every", "energy",
                 "output", "progress", "safety", "dtype", "kernel", "snapshots",
                 "snapshot_path", "devices")


@functools.lru_cache(maxsize=64)
def observer(sim: Simulator, config, receivers: tuple, terms: tuple):
    """observe(params, state) -> {"time", "receivers", "energy"}: these receivers
    and these energy terms only."""
    driven = ld.driven_mask(config)

    def observe(params, state):
        rec = {}
        for quantity, nodes in receivers:
            if nodes and nodes[0] == "load":
                # The total force of an applied load (a hammer), N.
                load = config.loads[nodes[1]]
                rec[quantity] = ld.load_amplitude(load, params["loads"][nodes[1]],
                                                  state.time) * load.nodes.size
                continue
            idx = np.asarray(nodes, np.int32)
            if quantity == "position":
                rec[quantity] = position(config, state)[idx]
            elif quantity == "acceleration":
                # Driven nodes do not accelerate with their force (it is a reaction).
                mass = ld.masses(config, params)[idx, None]
                free = ~driven[idx, None]
                rec[quantity] = jnp.where(free, state.force[idx] / mass, 0.0)
            else:
                rec[quantity] = getattr(state, quantity)[idx]
        return {"time": state.time, "receivers": rec,
                "energy": sim.energies(params, state, terms) if terms else {}}

    return observe


def _receiver_spec(config, receivers) -> tuple:
    if receivers is None:
        # A scene model may name its own sensors (a shaft's head sensors and its
        # hammer force).
        return getattr(config.model, "receivers", ())
    if not isinstance(receivers, dict):
        raise InputError("receivers must be a dict such as {'velocity': [0, 50, 99]}")
    spec = []
    for quantity, nodes in receivers.items():
        checks.choice("receivers quantity", quantity, RECEIVER_QUANTITIES)
        nodes = np.asarray(nodes, np.int64).reshape(-1)
        n = config.n_particles
        if nodes.size and (nodes.min() < -n or nodes.max() >= n):
            raise InputError(
                f"receivers[{quantity!r}] has node {int(nodes.max())}; "
                f"valid indices are 0..{n - 1}")
        spec.append((quantity, tuple(int(i) % n for i in nodes)))
    return tuple(spec)


def _energy_terms(requested) -> tuple:
    if requested is True:
        return energy.TERMS
    if requested is False or requested is None:
        return ()
    terms = (requested,) if isinstance(requested, str) else tuple(requested)
    for t in terms:
        checks.choice("energy term", t, energy.TERMS)
    return tuple(t for t in energy.TERMS if t in terms)


def _plan(duration, n_steps, dt, sample_every,
          samples: int = DEFAULT_SAMPLES) -> list[tuple[int, int]]:
    """The blocks a run records: [(n_samples, steps per sample), ...].

    With ``sample_every=None`` the run takes exactly its steps: at most
    ``samples`` (``DEFAULT_SAMPLES``, or the scene model's own) evenly spaced
    samples, and one more at the last step when they do not divide the run. A given ``sample_every`` rounds the run up to whole
    samples (as it always has)."""
    if (duration is None) == (n_steps is None):
        raise InputError("give exactly one of duration (seconds) or n_steps")
    if duration is not None:
        checks.positive("duration", duration, "s")
        n_steps = int(math.ceil(float(duration) / dt - 1e-9))
    elif int(n_steps) != n_steps or n_steps < 1:
        raise InputError(f"n_steps={n_steps!r} must be a positive integer")
    n_steps = int(n_steps)
    if sample_every is None:
        every = max(1, math.ceil(n_steps / samples))
        full, rest = divmod(n_steps, every)
        return [(full, every)] + ([(1, rest)] if rest else [])
    if int(sample_every) != sample_every or sample_every < 1:
        raise InputError(
            f"sample_every={sample_every!r} must be a positive integer number of steps "
            f"(or None for at most {DEFAULT_SAMPLES} samples)")
    every = int(sample_every)
    return [(max(1, int(math.ceil(n_steps / every))), every)]


def prepare(scene: Scene, dtype, sim: Simulator | None = None, params=None):
    """(engine params, initialised state) in ``dtype``, contacts allocated;
    ``params``: the engine params when the caller derived them already."""
    config = scene.config
    params = cast(engine_params(config, scene.params) if params is None else params,
                  dtype)
    state = cast(scene.state, dtype)
    if config.contact != "none" and state.contacts is None:
        pos = np.asarray(config.reference) + concrete(state.displacement)
        state = state._replace(contacts=init_contacts(config, pos, dtype))
    sim = sim or make_simulator(config, params)
    return params, sim.init(params, state)


def _host_chunks(n_samples: int, n_particles: int, sample_every: int) -> list[int]:
    """Split samples into a few equal host chunks (for checks and Ctrl-C)."""
    work = n_samples * sample_every * max(n_particles, 1)
    target = int(min(n_samples, max(1, work // 5_000_000)))
    target = min(target, 50)
    for k in range(target, 0, -1):
        if n_samples % k == 0 and (n_samples // k >= 8 or k == 1):
            return [n_samples // k] * k
    return [n_samples]


def _first_nonfinite(sim: Simulator, params, state, dt, n_steps):
    """(step offset, particle, quantity) of the first non-finite value."""

    @jax.jit
    def one(p, s):
        return sim.unpack(p, sim.step(p, sim.pack(p, s), dt))

    for k in range(1, n_steps + 1):
        state = one(params, state)
        for name in ("displacement", "velocity", "force"):
            bad = ~np.isfinite(concrete(getattr(state, name))).all(axis=1)
            if bad.any():
                return k, int(np.argmax(bad)), name
    return n_steps, -1, "state"


def _nonfinite(state) -> bool:
    for x in (state.displacement, state.velocity):
        val = concrete(x)
        if val is not None and not np.isfinite(val).all():
            return True
    return False


def _overflowed(state) -> bool:
    if state.contacts is None:
        return False
    flag = concrete(neighbors.overflowed(state.contacts.neighbours))
    return bool(flag) if flag is not None else False


def _check_memory(config, sim: Simulator, dtype) -> None:
    """Refuse a run that cannot fit in the memory of the device it runs on, before
    anything goes there (``dshaft.memory``)."""
    need = memory.run_bytes(config.n_particles, config.n_bonds, jnp.dtype(dtype).itemsize,
                            stencil=sim.backend.kernel == "stencil",
                            rotations=config.rotations, shear=config.shear)
    memory.require(
        f"a run of {config.n_particles} particles and {config.n_bonds} bonds "
        f"({sim.backend.describe()}, {jnp.dtype(dtype).name})", need,
        *memory.device_available(), "use a coarser spacing or a smaller scene"
        + ("" if jnp.dtype(dtype).itemsize == 4 else ", or float32"))


def run_mechanics(scene: Scene, duration=None, n_steps=None, dt=None, receivers=None,
                  sample_every=None, energy=True, output=None, progress: bool = False,
                  safety: float | None = None, dtype=None, kernel: str = "auto",
                  probes=None, snapshots=None, snapshot_path=None, devices=1,
                  **kwargs) -> Result:
    """Run a mechanics scene forward; see ``dshaft.run``."""
    if kwargs:
        checks.unknown_keys("dshaft.run arguments", kwargs, RUN_ARGUMENTS)
    if probes is not None:
        raise InputError("probes are for thermal scenes; use receivers for mechanics")
    config = scene.config
    engine = engine_params(config, scene.params)
    check_params(engine, config.n_particles, config.n_bonds)
    spec = _receiver_spec(config, receivers)
    terms = _energy_terms(energy)
    dtype = working_dtype(dtype)
    if safety is None:
        safety = getattr(config.model, "safety", DEFAULT_SAFETY)
    # The dashpots' dissipated work only where a recorded term needs it.
    sim = make_simulator(config, engine, kernel,
                         dissipation=bool({"dissipated", "total"} & set(terms)))
    n_devices = sharding.device_count(devices)
    sharding.check_scene(config, sim.backend, n_devices)
    _check_memory(config, sim, dtype)
    dt_used, h_crit = timestep.choose_time_step(config, engine, dt, safety,
                                                scene.state.velocity)
    # A scene model may record more densely by default (an echo record needs
    # thousands of samples).
    plan = _plan(duration, n_steps, dt_used, sample_every,
                 getattr(config.model, "samples", DEFAULT_SAMPLES))
    interval, snap_path = snapshot_io.resolve(snapshots, snapshot_path, output, "steps")
    if n_devices > 1:  # (one lattice across devices: ``dshaft.mechanics.sharding``)
        engine = sharding.replicate(engine, n_devices)
    params, state = prepare(scene, dtype, sim, engine)
    if n_devices > 1:
        sim, state = sharding.distribute(config, sim, state, n_devices)
    observe = observer(sim, config, spec, terms)
    dt_arr = cast(dt_used, dtype)
    # (jitted: observing eagerly would cost a tenth of a 1000-step run at 32k; the
    # same program gives the final state's stored energy and positions)
    first_and_last = _snapshot(sim, observe, terms)
    records = [first_and_last(params, state, config.reference)[0]]
    extra, steps_done = 0, 0
    # (snapshots: each piece ends at a snapshot step; see snapshot_io.split_chunks)
    pieces = snapshot_io.split_chunks([
        (size, every) for n_block, every in plan
        for size in _host_chunks(n_block, config.n_particles, every)], interval)
    with HostLoop(progress, sum(n for n, _ in plan)) as loop, \
            snapshot_io.open_series(snap_path) as series:
        snapshot_io.write_state(series, config, state)
        for size, every, keep, snapshot in pieces:
            start = state
            while True:
                new_state, obs = compiled_rollout(sim, observe, size, every)(
                    params, start, dt_arr)
                if not _overflowed(new_state):
                    break
                extra += max(4, neighbors.capacity(start.contacts.neighbours))
                pos = np.asarray(config.reference) + concrete(start.displacement)
                start = start._replace(contacts=grow(config, start.contacts, pos, extra))
            if _nonfinite(new_state):
                _blown_up(scene, sim, params, start, obs, records, dt_arr, dt_used,
                          h_crit, steps_done, size * every, every, spec, output)
            if keep:
                records.append(obs)
            state = new_state
            steps_done += size * every
            if snapshot:
                snapshot_io.write_state(series, config, state)
            loop.update(size if keep else 0)
    result = _result(scene, sim, params, records, dt_used, h_crit, state, spec,
                     loop.interrupted, first_and_last)
    if output is not None:
        result.save(output)
    return result


def _blown_up(scene, sim, params, start, obs, records, dt_arr, dt_used, h_crit,
              steps_done, n_steps, every, spec, output):
    """Raise ``SimulationError`` for a chunk that went non-finite, keeping (and
    saving) the samples recorded before the bad step."""
    k, particle, quantity = _first_nonfinite(sim, params, start, dt_arr, n_steps)
    done = sum(r["time"].shape[0] for r in records) - 1
    step_no = steps_done + k
    good = (k - 1) // every
    if good:
        records.append(jax.tree_util.tree_map(lambda x: x[:good], obs))
        done += good
    partial = _result(scene, sim, params, records, dt_used, h_crit, start, spec, True)
    if output is not None:
        partial.save(output)
    raise SimulationError(
        f"the run blew up at step {step_no} (t = {step_no * dt_used:.6g} s): "
        f"{quantity} of particle {particle} is not finite; dt = {dt_used:.4g} s, "
        f"critical {h_crit:.4g} s; the {done + 1} samples recorded before are kept "
        "(error.partial)",
        partial,
    )


def _nodes_of(config, nodes) -> list:
    """The node indices of a receiver (a load's force: the loaded nodes)."""
    if nodes and nodes[0] == "load":
        return [int(i) for i in config.loads[nodes[1]].nodes]
    return list(nodes)


@functools.lru_cache(maxsize=64)
def _stored_energy(sim: Simulator):
    """Jitted ``(params, state) -> elastic energy`` of a simulator's states."""
    return jax.jit(lambda params, state: sim.energies(params, state, ("elastic",))["elastic"])


@functools.lru_cache(maxsize=64)
def _snapshot(sim: Simulator, observe, terms: tuple):
    """Jitted ``(params, state, reference) -> (observation with a leading axis of one
    sample, elastic energy, absolute positions)``: the initial record, and at the
    end the final state's stored energy and positions, from one compiled program
    per scene size (the reference positions are an argument, not a constant)."""

    def snapshot(params, state, reference):
        obs = observe(params, state)
        elastic = (obs["energy"]["elastic"] if "elastic" in terms
                   else sim.energies(params, state, ("elastic",))["elastic"])
        disp = state.displacement
        return (jax.tree_util.tree_map(lambda x: x[None], obs), elastic,
                reference.astype(disp.dtype) + disp)  # (= config.position)

    return jax.jit(snapshot)


def _result(scene, sim, params, records, dt, h_crit, state: MechState, spec,
            interrupted, snapshot=None) -> Result:
    config = scene.config
    obs = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *records)
    # The step leaves the stencil's bond energy to ``energies``: the final state
    # carries the full stored energy.
    if snapshot is None:
        state = state._replace(elastic=_stored_energy(sim)(params, state))
        pos = position(config, state)
    else:
        _, elastic, pos = snapshot(params, state, config.reference)
        state = state._replace(elastic=elastic)
    final = FinalState(position=pos, velocity=state.velocity,
                       displacement=state.displacement,
                       angular_velocity=state.angular_velocity,
                       bond_intact=state.bond_intact, time=state.time, state=state)
    energy_rec = obs["energy"]
    summary = {
        "n_samples": int(obs["time"].shape[0]),
        "n_steps": int(round(float(concrete(state.time)) / dt)) if dt else 0,
        "bonds_broken": int(np.sum(~np.asarray(concrete(state.bond_intact), bool))),
        "backend": sim.backend.describe(),
    }
    if sim.backend.reason:
        summary["backend_reason"] = sim.backend.reason
    tot = concrete(energy_rec["total"]) if "total" in energy_rec else None
    if tot is not None:
        e0 = tot[0]
        # Relative to the largest energy in play (a scene struck from rest starts
        # at zero: the work done on it is the scale).
        scale = max([abs(float(e0)), 1e-300] + [
            float(np.max(np.abs(concrete(v)))) for v in energy_rec.values()])
        summary["energy_drift"] = float(np.max(np.abs(tot - e0)) / scale)
    return Result(times=obs["time"], receivers=obs["receivers"], energy=energy_rec,
                  final=final, dt=float(dt), critical_dt=float(h_crit), scene=scene,
                  receiver_nodes={q: _nodes_of(config, nodes) for q, nodes in spec},
                  summary=summary, interrupted=interrupted)
