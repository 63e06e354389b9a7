"""``dshaft.run``: a scene forward in time, recording receivers and energies.

The run is split on the host into chunks of compiled ``rollout`` calls. Between
chunks the driver checks, on concrete values (also under ``jax.grad``, through the
tracers' primal values), that nothing became NaN/Inf and that the neighbour list did
not overflow; an overflowed chunk is re-run from its start with a larger list, so
results are identical to a run allocated large from the start. A run that blows up
raises ``SimulationError`` naming the step, the particle and the quantity, with the
samples recorded before it in ``error.partial``; Ctrl-C returns (or saves) what was
recorded so far, flagged ``interrupted``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks, integrate, timestep
from dshaft.errors import InputError, SimulationError
from dshaft.rollout import compiled_rollout
from dshaft.scene import MechState, Scene, position

# Default fraction of the critical time step; chosen from the dt sweeps in
# ``dshaft bench`` (run time against error), see README.
DEFAULT_SAFETY = 0.1
RECEIVER_QUANTITIES = ("position", "displacement", "velocity", "acceleration", "force")


@dataclasses.dataclass
class FinalState:
    """The last state, with absolute positions (``position``, (N, 3), m)."""

    position: Any
    velocity: Any
    displacement: Any
    angular_velocity: Any
    bond_intact: Any
    time: Any
    state: Any


@dataclasses.dataclass
class Result:
    """What ``dshaft.run`` recorded.

    times: (n_samples,) s. receivers[q]: (n_samples, n_receivers, 3) for each
    requested quantity q. energy[k]: (n_samples,) J for kinetic, rotational,
    elastic, gravitational, dissipated, external, total. probes: thermal probes
    (thermal scenes). final: ``FinalState``. dt: time step, s. critical_dt: s.
    summary: scalars describing the run. interrupted: stopped early by Ctrl-C.
    """

    times: Any
    receivers: dict
    energy: dict
    final: Any
    dt: float
    critical_dt: float
    scene: Scene
    receiver_nodes: dict
    probes: dict = dataclasses.field(default_factory=dict)
    summary: dict = dataclasses.field(default_factory=dict)
    interrupted: bool = False

    def save(self, path) -> None:
        from dshaft.io import save_result

        save_result(self, path)


def _cast(tree, dtype):
    def cast(x):
        if isinstance(x, (np.ndarray, np.floating, float)) and np.issubdtype(
            np.asarray(x).dtype, np.floating
        ):
            return jnp.asarray(x, dtype)
        if isinstance(x, np.ndarray):
            return jnp.asarray(x)
        return x

    return jax.tree_util.tree_map(cast, tree)


def working_dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


@functools.lru_cache(maxsize=64)
def simulator(config):
    """The (init, step, stepper) of a config, built once per distinct scene layout.

    ``stepper`` is what time loops run (``dshaft.packed``: the stencil path's steps
    on sub-lattice arrays between observations)."""
    from dshaft import packed

    sim = integrate.make_step(config)
    return integrate.Simulator(jax.jit(sim.init), sim.step,
                               packed.make_stepper(config, sim.step))


@functools.lru_cache(maxsize=64)
def observer(config, receivers: tuple):
    """observe(params, state) -> {"time", "receivers", "energy"} for these receivers."""

    def observe(params, state):
        rec = {}
        for quantity, nodes in receivers:
            idx = np.asarray(nodes, np.int32)
            if quantity == "position":
                rec[quantity] = position(config, state)[idx]
            elif quantity == "displacement":
                rec[quantity] = state.displacement[idx]
            elif quantity == "velocity":
                rec[quantity] = state.velocity[idx]
            elif quantity == "force":
                rec[quantity] = state.force[idx]
            else:
                # Driven nodes do not accelerate with their force (it is a reaction).
                mass = integrate.masses(config, params)[idx, None]
                free = ~np.asarray(integrate.driven_mask(config))[idx, None]
                rec[quantity] = jnp.where(free, state.force[idx] / mass, 0.0)
        return {
            "time": state.time,
            "receivers": rec,
            "energy": integrate.energies(config, params, state),
        }

    return observe


def _receiver_spec(config, receivers) -> tuple:
    if receivers is None:
        return ()
    if not isinstance(receivers, dict):
        raise InputError(
            "receivers must be a dict such as {'velocity': [0, 50, 99]}"
        )
    spec = []
    for quantity, nodes in receivers.items():
        checks.choice("receivers quantity", quantity, RECEIVER_QUANTITIES)
        nodes = np.asarray(nodes, np.int64).reshape(-1)
        n = config.n_particles
        if nodes.size and (nodes.min() < -n or nodes.max() >= n):
            raise InputError(
                f"receivers[{quantity!r}] has node {int(nodes.max())}; "
                f"valid indices are 0..{n - 1}"
            )
        spec.append((quantity, tuple(int(i) % n for i in nodes)))
    return tuple(spec)


def _steps(duration, n_steps, dt, sample_every) -> tuple[int, int]:
    if int(sample_every) != sample_every or sample_every < 1:
        raise InputError(
            f"sample_every={sample_every!r} must be a positive integer number of steps"
        )
    sample_every = int(sample_every)
    if (duration is None) == (n_steps is None):
        raise InputError("give exactly one of duration (seconds) or n_steps")
    if duration is not None:
        checks.positive("duration", duration, "s")
        n_steps = int(math.ceil(float(duration) / dt - 1e-9))
    elif int(n_steps) != n_steps or n_steps < 1:
        raise InputError(f"n_steps={n_steps!r} must be a positive integer")
    n_samples = max(1, int(math.ceil(int(n_steps) / sample_every)))
    return n_samples, sample_every


def prepare(scene: Scene, dtype):
    """Params and initialised state in ``dtype``, contacts allocated."""
    config = scene.config
    params = _cast(scene.params, dtype)
    state = _cast(scene.state, dtype)
    if config.contact != "none" and state.contacts is None:
        from dshaft.contacts.unbonded import init_contacts

        pos = np.asarray(config.reference) + np.asarray(timestep.concrete(state.displacement))
        state = state._replace(contacts=init_contacts(config, pos, dtype))
    return params, simulator(config).init(params, state)


def _host_chunks(n_samples: int, n_particles: int, sample_every: int) -> list[int]:
    """Split samples into a few equal host chunks (for checks and Ctrl-C)."""
    work = n_samples * sample_every * max(n_particles, 1)
    target = int(min(n_samples, max(1, work // 5_000_000)))
    target = min(target, 50)
    for k in range(target, 0, -1):
        if n_samples % k == 0 and (n_samples // k >= 8 or k == 1):
            return [n_samples // k] * k
    return [n_samples]


def _first_nonfinite(config, params, state, dt, n_steps):
    """(step offset, particle, quantity) of the first non-finite value."""
    step = jax.jit(simulator(config).step)
    for k in range(1, n_steps + 1):
        state = step(params, state, dt)
        for name in ("displacement", "velocity", "force"):
            arr = np.asarray(timestep.concrete(getattr(state, name)))
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                return k, int(np.argmax(bad)), name
    return n_steps, -1, "state"


def _nonfinite(state) -> bool:
    for x in (state.displacement, state.velocity):
        val = timestep.concrete(x)
        if val is not None and not np.isfinite(val).all():
            return True
    return False


def _overflowed(state) -> bool:
    if state.contacts is None:
        return False
    from dshaft import neighbors

    flag = timestep.concrete(neighbors.overflowed(state.contacts.neighbours))
    return bool(flag) if flag is not None else False


def run(scene: Scene, duration=None, n_steps=None, dt=None, receivers=None,
        sample_every=1, probes=None, output=None, progress: bool = False,
        safety: float = DEFAULT_SAFETY, **kwargs) -> Result:
    """Run a scene forward; see ``Result`` for what comes back.

    Mechanics: ``duration`` (s) or ``n_steps``; ``dt`` (s) or None for
    ``safety`` x the critical step; ``receivers`` {quantity: node indices} with
    quantity in position/displacement/velocity/acceleration/force (displacement
    from the reference lattice keeps full precision in float32, absolute position
    does not); ``sample_every`` in steps.
    Thermal scenes take ``probes`` and ``sample_every`` in seconds (see
    ``dshaft.thermal``). ``output``: an HDF5 path written at the end, and also when
    the run is interrupted or fails, with what was recorded so far.
    """
    if getattr(scene.config, "kind", "mechanics") == "thermal":
        from dshaft.thermal import run_thermal

        return run_thermal(scene, duration=duration, n_steps=n_steps, dt=dt,
                           probes=probes, sample_every=sample_every, output=output,
                           progress=progress, **kwargs)
    if kwargs:
        checks.unknown_keys("dshaft.run arguments", kwargs, [
            "duration", "n_steps", "dt", "receivers", "sample_every", "output",
            "progress", "safety"])
    if probes is not None:
        raise InputError("probes are for thermal scenes; use receivers for mechanics")
    config = scene.config
    spec = _receiver_spec(config, receivers)
    dtype = working_dtype()
    dt_used, h_crit = timestep.choose_time_step(
        config, scene.params, dt, safety, scene.state.velocity
    )
    n_samples, every = _steps(duration, n_steps, dt_used, sample_every)
    params, state = prepare(scene, dtype)
    observe = observer(config, spec)
    dt_arr = jnp.asarray(dt_used, dtype)
    first = observe(params, state)
    records = [jax.tree_util.tree_map(lambda x: x[None], first)]
    extra = 0
    with HostLoop(progress, n_samples) as loop:
        for size in _host_chunks(n_samples, config.n_particles, every):
            start = state
            while True:
                roll = compiled_rollout(simulator(config).stepper, observe, size, every)
                new_state, obs = roll(params, start, dt_arr)
                if not _overflowed(new_state):
                    break
                from dshaft.contacts.unbonded import grow

                extra += max(4, neighbors_capacity(start))
                pos = np.asarray(config.reference) + timestep.concrete(start.displacement)
                start = start._replace(contacts=grow(config, start.contacts, pos, extra))
            if _nonfinite(new_state):
                k, particle, quantity = _first_nonfinite(
                    config, params, start, dt_arr, size * every
                )
                done = sum(r["time"].shape[0] for r in records) - 1
                step_no = done * every + k
                # Keep this chunk's samples recorded before the bad step.
                good = (k - 1) // every
                if good:
                    records.append(jax.tree_util.tree_map(lambda x: x[:good], obs))
                    done += good
                partial = _result(scene, records, dt_used, h_crit, start, spec, True)
                if output is not None:
                    partial.save(output)
                raise SimulationError(
                    f"the run blew up at step {step_no} (t = {step_no * dt_used:.6g} s): "
                    f"{quantity} of particle {particle} is not finite; dt = "
                    f"{dt_used:.4g} s, critical {h_crit:.4g} s; the {done + 1} samples "
                    "recorded before are kept (error.partial)",
                    partial,
                )
            records.append(obs)
            state = new_state
            loop.update(size)
    result = _result(scene, records, dt_used, h_crit, state, spec, loop.interrupted)
    if output is not None:
        result.save(output)
    return result


def neighbors_capacity(state) -> int:
    from dshaft import neighbors

    return neighbors.capacity(state.contacts.neighbours)


class HostLoop:
    """The host side of a chunked run: an optional progress bar, and Ctrl-C.

    ``with HostLoop(progress, total) as loop: ... loop.update(n)``; a
    KeyboardInterrupt inside the block ends it quietly with ``loop.interrupted``
    set, so that the caller keeps (and saves) what was recorded.
    """

    def __init__(self, enabled: bool, total: int):
        self.interrupted = False
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="sample")

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.bar is not None:
            self.bar.close()
        if exc_type is KeyboardInterrupt:
            self.interrupted = True
            return True
        return False


def _result(scene, records, dt, h_crit, state: MechState, spec, interrupted) -> Result:
    config = scene.config
    obs = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *records)
    final = FinalState(
        position=position(config, state),
        velocity=state.velocity,
        displacement=state.displacement,
        angular_velocity=state.angular_velocity,
        bond_intact=state.bond_intact,
        time=state.time,
        state=state,
    )
    energy = obs["energy"]
    e0 = timestep.concrete(energy["total"][0])
    summary = {
        "n_samples": int(obs["time"].shape[0]),
        "n_steps": int(round(float(timestep.concrete(state.time)) / dt)) if dt else 0,
        "bonds_broken": int(np.sum(~np.asarray(timestep.concrete(state.bond_intact), bool))),
    }
    tot = timestep.concrete(energy["total"])
    if tot is not None and e0 is not None:
        scale = max(abs(float(e0)), float(np.max(np.abs(tot))), 1e-300)
        summary["energy_drift"] = float(np.max(np.abs(tot - e0)) / scale)
    return Result(
        times=obs["time"],
        receivers=obs["receivers"],
        energy=energy,
        final=final,
        dt=float(dt),
        critical_dt=float(h_crit),
        scene=scene,
        receiver_nodes={q: list(nodes) for q, nodes in spec},
        summary=summary,
        interrupted=interrupted,
    )
