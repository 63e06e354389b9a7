"""``run_thermal``: a thermal scene forward in time (what ``dshaft.run`` calls).

The step comes from the scene's ``Simulator`` (``dshaft.make_simulator``; the
thermal factory is ``dshaft.thermal.step.thermal_simulator``): each compiled chunk
packs the state with its fixed fields once (``sim.pack``: conductances and bond
factors once per chunk), then integrates the explicit heat map with diffrax:
``Euler`` on the term ``sim.forces(y, dt)/dt`` (the step's increment) with
``StepTo`` at the step times (so each diffrax step is exactly one network step),
``SaveAt(ts=..., fn=observe)`` so only probes, the field extremes and the heat terms
are recorded, and ``RecursiveCheckpointAdjoint`` for gradients. ``method="scan"``
runs ``sim.step`` through the shared ``dshaft.rollout`` driver instead, for the
overhead comparison in the benchmark. The run is split on the host into chunks, so
Ctrl-C returns (and saves) the samples recorded so far, flagged ``interrupted``.
"""

from __future__ import annotations

import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft import snapshots as snapshot_io
from dshaft._util import concrete, working_dtype
from dshaft.errors import InputError
from dshaft.mechanics.simulator import Simulator, make_simulator
from dshaft.result import HostLoop, Result, ThermalFinal
from dshaft.rollout import CountedJit, Loop, rollout
from dshaft.thermal import packed
from dshaft.thermal import probes as probe_stencils
from dshaft.thermal.config import device_geometry
from dshaft.thermal.materials import check_radius
from dshaft.thermal.step import Carry, check_dt, critical_dt, make_increment, run_box

SAFETY = 0.95  # default step as a fraction of the monotonicity limit
LIMIT_PEAK_C = 70.0
LIMIT_DIFFERENCE_C = 20.0


def default_probe(config):
    geo = config.dim("geometry")
    if geo == "slab":
        return [(0.0, 0.0, config.dim("thickness") / 2)]
    if geo == "cylinder":
        return [(0.0, 0.0, config.dim("length") / 2)]
    if geo == "shaft":
        return [(0.0, 0.0, -config.dim("length") / 2)]
    return [(0.0, 0.0, 0.0)]


def probe_stencil(config, probes) -> probe_stencils.Stencil:
    """The interpolation stencils of probe points (x, y, z) m of the whole body
    (``None``: the scene's default probe), ``dshaft.thermal.probes.stencil``."""
    points = default_probe(config) if probes is None else probes
    return probe_stencils.stencil(config, points)


def probe_nodes(config, probes) -> np.ndarray:
    """Flat grid indices of the sites the probes read: the union of their
    interpolation stencils, ascending (what a compiled chunk records)."""
    return probe_stencil(config, probes).sites


def cage_probes(scene, cables: int | None = None, cover: float = 0.075,
                every: float = 0.3, offset=(0.0, 0.0), angles=None):
    """TIP-like sensor layout (ASTM D7949): thermal wires on the cage circle of
    radius R - cover about the cage centre ``offset`` (dx, dy) m, at ``angles``
    (degrees from +x) or, by default, ``cables`` (4) wires spaced evenly from
    0 degrees; a reading every ``every`` m from the head to the toe. ``cables``
    with ``angles`` must be their number. Returns (n, 3) points, m, depth-major
    (shaft scenes: z from 0 down to -length; cylinders: z from 0 up to length).
    A wire outside the nominal radius raises ``InputError``."""
    config = scene.config
    geo = config.dim("geometry")
    if geo not in ("shaft", "cylinder"):
        raise InputError("cage_probes needs a drilled_shaft or thermal_cylinder "
                         f"scene, not {config.builder}")
    if cables is not None:
        checks.scalars(cables=cables)
        if int(cables) != cables or cables < 1:
            raise InputError(f"cables={cables!r} must be a positive integer")
    if angles is None:
        n = 4 if cables is None else int(cables)
        theta = 360.0 * np.arange(n) / n
    else:
        theta = np.atleast_1d(np.asarray(angles, float))
        if theta.ndim != 1 or not np.all(np.isfinite(theta)):
            raise InputError(f"angles={angles!r} must be a sequence of degrees")
        if cables is not None and int(cables) != theta.size:
            raise InputError(f"cables={cables!r} but {theta.size} angles are given")
    offset = np.asarray(offset, float)
    if offset.shape != (2,) or not np.all(np.isfinite(offset)):
        raise InputError(f"offset={offset.tolist()!r} must be (dx, dy) in metres")
    radius, length = config.dim("radius"), config.dim("length")
    checks.in_range("cover", cover, 0.0, radius, high_open=True)
    checks.positive("every", every, "m")
    a = np.radians(theta)
    xy = offset + (radius - cover) * np.stack([np.cos(a), np.sin(a)], 1)
    out = np.hypot(xy[:, 0], xy[:, 1]) > radius
    if out.any():
        k = int(np.argmax(out))
        raise InputError(f"the wire at {theta[k]:g} deg of a cage offset by "
                         f"({offset[0]:g}, {offset[1]:g}) m lies "
                         f"{np.hypot(*xy[k]):.4g} m from the axis, outside the "
                         f"radius {radius:g} m")
    depth = np.arange(0.0, length + 1e-9, every)
    z = -depth if geo == "shaft" else depth
    return np.array([(x, y, zz) for zz in z for x, y in xy])


def make_observe(config, probe_idx: tuple, sim: Simulator):
    """observe(params, geom, state) -> the fields at the sites ``probe_idx`` (flat
    grid indices: the probes' stencil sites, ``probe_nodes``), the field extremes
    and the heat terms of the whole body (``sim.energies``)."""
    idx = np.asarray(probe_idx, np.int64)
    centre, surface = config.centre_nodes, config.surface_nodes

    def observe(params, geom, state):
        # Indices are recorded as floats: diffrax pre-fills its outputs with inf.
        temp = state.temperature.reshape(-1)
        alpha = state.hydration
        field = jnp.where(geom.peak.reshape(-1), temp, -jnp.inf)
        out = {"time": state.time, "temperature": temp[idx],
               "hydration": alpha.reshape(-1)[idx],
               "peak": jnp.max(field),
               "peak_node": jnp.argmax(field).astype(temp.dtype),
               "energy": sim.energies(params, state)}
        if centre.size:
            diff = temp[centre] - temp[surface]
            out["difference"] = jnp.max(diff)
            out["difference_pair"] = jnp.argmax(diff).astype(temp.dtype)
        return out

    return observe


@functools.lru_cache(maxsize=64)
def compiled_chunk(config, probe_idx: tuple, n_samples: int, n_sub: int, method: str,
                   box=None) -> CountedJit:
    """chunk(params, geom, state, t0, dt) -> (observations, final state), jitted:
    ``n_samples`` samples of ``n_sub`` steps each, by ``method``.

    box: the static grid box hydration is computed in (None = the nominal
    ``step.hydration_box``, see ``step.run_box``)."""
    sim = make_simulator(config, {})  # a thermal simulator depends on the config only
    observe = make_observe(config, probe_idx, sim)
    n_steps = n_samples * n_sub

    # The loop runs on the carry's own layout (the sub-lattices, ``step.Carry``);
    # observations and the final state see the dense one (``sim.unpack``).
    increment = make_increment(config, box)

    def chunk_diffrax(params, geom, state, t0, dt):
        carry = sim.pack(params, state, geom, box)
        fixed = carry.with_state(None)

        def vector_field(t, y, args):
            inc = increment(args[0], args[1].with_state(y), dt)
            return jax.tree_util.tree_map(lambda a: a / dt, inc)

        term = diffrax.ODETerm(vector_field)

        def sample(y, k):
            # One solve per sample, saving its end only: with no dense output to
            # interpolate, the step need not keep y0 and updates y in place (a
            # SaveAt(ts) over the whole chunk copied the state every step).
            step_ts = t0 + dt * (k * n_sub + jnp.arange(n_sub + 1)).astype(dt.dtype)
            sol = diffrax.diffeqsolve(
                term, diffrax.Euler(), t0=step_ts[0], t1=step_ts[-1], dt0=None, y0=y,
                args=(params, fixed), saveat=diffrax.SaveAt(t1=True),
                stepsize_controller=diffrax.StepTo(ts=step_ts), max_steps=n_sub,
                adjoint=diffrax.RecursiveCheckpointAdjoint(
                    checkpoints=max(1, math.isqrt(n_sub))),
                throw=True)
            y = jax.tree_util.tree_map(lambda a: a[-1], sol.ys)
            return y, observe(params, geom, sim.unpack(params, fixed.with_state(y)))

        # Under jax.grad keep only the sample boundaries (as ``rollout`` does).
        final, obs = jax.lax.scan(jax.checkpoint(sample) if n_samples > 1 else sample,
                                  carry.state, jnp.arange(n_samples))
        return obs, sim.unpack(params, fixed.with_state(final))

    def chunk_scan(params, geom, state, t0, dt):
        fixed: Carry = sim.pack(params, state, geom, box)
        # The scan carries the packed state only; the chunk's fixed arrays stay
        # outside it.
        loop = Loop(lambda p, s, h: sim.step(p, fixed.with_state(s), h).state,
                    lambda p, s: fixed.state,
                    lambda p, s: sim.unpack(p, fixed.with_state(s)))
        final, obs = rollout(loop, lambda p, s: observe(p, geom, s), params, state,
                             n_samples, n_sub, dt)
        return obs, final

    # (params, geom, state, t0, dt) -> (observations, final state), traces counted
    return CountedJit(chunk_diffrax if method == "diffrax" else chunk_scan)


def _time_step(config, params, dt, interval, dtype):
    h_crit = critical_dt(config, params, dtype)
    if dt is None and h_crit is None:
        raise InputError("dt=None needs concrete params to find the stability limit; "
                         "give dt (s) when calling dshaft.run under jax.jit")
    if dt is None:
        if interval <= SAFETY * h_crit:  # record every step (e.g. dshaft.run's default)
            return (SAFETY * h_crit if math.isfinite(h_crit) else interval), 1, h_crit
        n_sub = max(1, math.ceil(interval / (SAFETY * h_crit) - 1e-9))
        return interval / n_sub, n_sub, h_crit
    checks.positive("dt", dt, "s")
    check_dt(float(dt), h_crit)
    n_sub = max(1, int(round(interval / float(dt))))
    return float(dt), n_sub, h_crit


def _chunks(n_samples, work_per_sample, target=4e8, max_chunks=50):
    """Host chunk sizes (in samples) of about ``target`` site-steps each (sites of
    the sub-lattices a chunk computes on: about 3 s of this 2-core CPU, so that a
    chunk's packing, a tenth of a second, stays a few per cent); equal sizes where
    a divisor allows, so that a run compiles its chunk once."""
    per = max(1, int(target // max(work_per_sample, 1)))
    k0 = min(max_chunks, max(1, math.ceil(n_samples / per)))
    for k in range(k0, min(n_samples, 4 * k0) + 1):
        if n_samples % k == 0:
            return [n_samples // k] * k
    size = math.ceil(n_samples / k0)
    sizes = [size] * (n_samples // size)
    if n_samples % size:
        sizes.append(n_samples % size)
    return sizes


def run_thermal(scene, duration=None, n_steps=None, dt=None, probes=None,
                sample_every=3600.0, output=None, progress: bool = False,
                method: str = "diffrax", dtype=None, snapshots=None, snapshot_path=None,
                **kwargs):
    """Integrate a thermal scene; returns a ``dshaft.Result``.

    duration (s) or n_steps; dt (s), None = 0.95 x the monotonicity limit, shortened
    so that an integer number of steps fills ``sample_every`` (s, the recording
    interval; an interval shorter than that step records every step); probes:
    (x, y, z) points in metres of the whole body, the field interpolated there
    (``dshaft.thermal.probes``: exact for linear fields; points are mirrored into
    a modelled quarter). A radius profile outside its band, or not mirror-symmetric
    in a quarter model, raises ``InputError`` (``materials.check_radius``). ``output``: HDF5 path,
    written at the end or on Ctrl-C. method: "diffrax" (default) or "scan".
    snapshots: write the node fields every that many seconds (rounded to whole
    steps) to ``snapshot_path`` or beside ``output`` (``dshaft.snapshots``).
    """
    if kwargs:
        checks.unknown_keys("dshaft.run arguments (thermal)", kwargs, [
            "duration", "n_steps", "dt", "probes", "sample_every", "output",
            "progress", "method", "dtype", "snapshots", "snapshot_path"])
    checks.choice("method", method, ("diffrax", "scan"))
    checks.positive("sample_every", sample_every, "s")
    config = scene.config
    dtype = working_dtype(dtype)
    check_radius(config, scene.params)
    stencil = probe_stencil(config, probes)
    probe_idx = tuple(int(i) for i in stencil.sites)
    dt_used, n_sub, h_crit = _time_step(config, scene.params, dt, float(sample_every),
                                        dtype)
    if (duration is None) == (n_steps is None):
        raise InputError("give exactly one of duration (seconds) or n_steps")
    if n_steps is not None:
        if int(n_steps) != n_steps or n_steps < 1:
            raise InputError(f"n_steps={n_steps!r} must be a positive integer")
        duration = int(n_steps) * dt_used
    checks.positive("duration", duration, "s")
    n_samples = max(1, math.ceil(float(duration) / (dt_used * n_sub) - 1e-9))
    interval, snap_path = snapshot_io.resolve(snapshots, snapshot_path, output, "s")
    sim = make_simulator(config, scene.params)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene.params)
    state = sim.init(params, jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype),
                                                    scene.state))
    geom = device_geometry(config, dtype)
    box = run_box(config, scene.params)
    observe = make_observe(config, probe_idx, sim)
    # (jitted, as the mechanics driver's: eager, the first observation of a 5 cm
    # shaft took 0.68 s)
    records = [jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None],
                                      jax.jit(observe)(params, geom, state))]
    dt_arr = jnp.asarray(dt_used, dtype)
    pieces = snapshot_io.split_chunks(
        [(size, n_sub) for size in _chunks(
            n_samples, 4 * math.prod(packed.cells(config.grid.shape)) * n_sub)],
        None if interval is None else max(1, round(interval / dt_used)))
    points = None if snap_path is None else config.grid.node_positions()
    with HostLoop(progress, n_samples) as loop, \
            snapshot_io.open_series(snap_path, points) as series:
        snapshot_io.write_state(series, config, state)
        for size, every, keep, snapshot in pieces:
            # (box only when given: the lru_cache keys on the arguments as passed)
            fn = compiled_chunk(config, probe_idx, size, every, method,
                                *(() if box is None else (box,)))
            obs, state = fn(params, geom, state, state.time, dt_arr)
            if keep:
                records.append(obs)
            if snapshot:
                snapshot_io.write_state(series, config, state)
            loop.update(size if keep else 0)
    result = _result(scene, params, records, state, stencil, dt_used, h_crit,
                     n_sub, loop.interrupted)
    if output is not None:
        result.save(output)
    return result


def _result(scene, params, records, state, stencil, dt, h_crit, n_sub, interrupted):
    config = scene.config
    obs = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *records)
    grid = config.grid
    flat = np.flatnonzero(grid.node.reshape(-1))
    positions = grid.positions().reshape(-1, 3)
    alpha = state.hydration.reshape(-1)
    final = ThermalFinal(temperature=state.temperature.reshape(-1)[flat],
                         hydration=alpha[flat], position=positions[flat], state=state)
    energy = dict(obs["energy"])
    energy["boundary"] = energy["convected"] + energy["fixed"]
    energy["balance_error"] = (energy["stored"] - energy["generated"]
                               - energy["boundary"])
    # The chunks record the stencils' sites; the probes are their weighted sums.
    probes = {"temperature": stencil.apply(obs["temperature"]),
              "hydration": stencil.apply(obs["hydration"]),
              "points": stencil.points}
    return Result(times=obs["time"], receivers={}, energy=energy, final=final, dt=dt,
                  critical_dt=float("nan") if h_crit is None else h_crit, scene=scene,
                  receiver_nodes={}, probes=probes,
                  summary=summarize(config, obs, energy, positions, n_sub, dt),
                  interrupted=interrupted)


def summarize(config, obs, energy, positions, n_sub, dt) -> dict:
    """Peak temperature (where/when), max centre-to-surface difference (when, depth),
    the 70 C / 20 C flags and the relative heat-balance error."""
    times = concrete(obs["time"])
    peak = concrete(obs["peak"])
    if times is None or peak is None:
        return {}
    k = int(np.argmax(peak))
    node = int(concrete(obs["peak_node"])[k])
    out = {"n_samples": int(times.size), "n_steps": int((times.size - 1) * n_sub),
           "peak_temperature": float(peak[k]), "peak_time": float(times[k]),
           "peak_position": positions[node].tolist(),
           "exceeds_70C": bool(peak[k] > LIMIT_PEAK_C)}
    if "difference" in obs:
        diff = concrete(obs["difference"])
        j = int(np.argmax(diff))
        pair = int(concrete(obs["difference_pair"])[j])
        out.update(max_difference=float(diff[j]), max_difference_time=float(times[j]),
                   max_difference_z=float(positions[config.centre_nodes[pair], 2]),
                   exceeds_20C=bool(diff[j] > LIMIT_DIFFERENCE_C))
    stored = concrete(energy["stored"])
    err = concrete(energy["balance_error"])
    scale = max(float(np.max(np.abs(stored))), float(np.max(np.abs(
        concrete(energy["generated"])))), 1e-300)
    out["energy_balance_error"] = float(np.max(np.abs(err)) / scale)
    return out
