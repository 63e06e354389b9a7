"""The stencil path's time loop on the sub-lattice arrays themselves.

``dshaft.stencil`` evaluates the bond forces on four simple-cubic sub-lattices. A
step on (N, 3) particle arrays pays, every step, for laying the displacements out on
the sub-lattices and gathering the forces back (a quarter to a third of the step on
a 32k block). So between two observations ``dshaft.rollout`` runs the steps on a
``PackedState`` whose displacement, velocity and force are [basis][component]
arrays, and converts once at each end (``pack``/``unpack``). The scheme is
``integrate.make_step``'s, operation for operation: velocity Verlet, fixed and
prescribed-velocity nodes, force loads and their work, gravity, the dashpots'
exact discrete work. Empty sites of a partial lattice carry zero force and stay at
rest (their mass is 1 kg so the kicks divide by something; gravity skips them).

Applies (``applicable``, static) where the stencil does and the scene has no
unbonded contacts and no rotations; otherwise ``pack`` returns the state as it is
and the loop takes ``integrate.make_step``'s step.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import stencil
from dshaft.integrate import driven_mask, load_amplitude
from dshaft.scene import MechState


class PackedState(NamedTuple):
    displacement: Any  # [basis][component] (nx, ny, nz) m
    velocity: Any
    force: Any  # total force of the last evaluation, N
    damping_force: Any  # its dashpot part, or None
    time: jax.Array
    dissipated: jax.Array
    external_work: jax.Array
    base: MechState  # the rest of the state, carried unchanged


class Stepper(NamedTuple):
    """What ``dshaft.rollout`` loops with: ``step`` on whatever ``pack`` returns."""

    pack: Callable  # (params, MechState) -> inner state
    step: Callable  # (params, inner, dt) -> inner
    unpack: Callable  # (params, inner) -> MechState


def applicable(config, params) -> bool:
    """Static: the stencil applies, and nothing in the scene needs particle arrays."""
    return (stencil.applicable(config) and stencil.supports(config, params)
            and config.contact == "none" and not config.rotations)


class _Sites(NamedTuple):
    """Per-basis static index data of a set of nodes."""

    basis: tuple  # for each basis b: flat cell indices (int32) of the nodes there


def _sites(lay, nodes) -> _Sites:
    site = lay.site_of_particle[np.asarray(nodes, np.int64)]
    n_cells = int(np.prod(lay.cells))
    return _Sites(tuple(np.asarray(site[site // n_cells == b] % n_cells, np.int32)
                        for b in range(4)))


def _scatter(field, sites: _Sites, values, mode: str):
    """field[b][c] at the sites: add (``mode="add"``) or set ``values[c]``."""
    out = []
    for b, row in enumerate(field):
        idx = sites.basis[b]
        if idx.size == 0:
            out.append(row)
            continue
        new = []
        for c, x in enumerate(row):
            flat = x.reshape(-1)
            flat = flat.at[idx].add(values[c]) if mode == "add" else flat.at[idx].set(
                values[c])
            new.append(flat.reshape(x.shape))
        out.append(tuple(new))
    return tuple(out)


def _moved(new, old, sites: _Sites, direction) -> jax.Array:
    """Sum over the sites (repeats counted) of ``direction . (new - old)``."""
    total = 0.0
    for b in range(4):
        idx = sites.basis[b]
        for c in range(3):
            if idx.size and direction[c] != 0:
                step = new[b][c].reshape(-1)[idx] - old[b][c].reshape(-1)[idx]
                total = total + float(direction[c]) * jnp.sum(step)
    return total


def _tsum(tree):
    return sum(jnp.sum(x) for x in jax.tree_util.tree_leaves(tree))


def make_stepper(config, flat_step: Callable) -> Stepper:
    """The rollout loop of a config; ``flat_step`` is ``integrate.make_step``'s."""
    if not stencil.fits(config) or config.contact != "none" or config.rotations:
        return Stepper(lambda p, s: s, flat_step, lambda p, s: s)
    # Whether the packed loop runs is decided again when ``pack`` is traced
    # (``applicable``: parameter shapes, and ``stencil.disabled``).
    lay = stencil.layout(config)
    tmap = jax.tree_util.tree_map
    occupancy = lay.occupancy.astype(bool)

    def on_sites(particle_mask):
        """(4, nx, ny, nz) bool: the sites of the particles where the mask is set."""
        out = np.zeros(occupancy.size, bool)
        out[lay.site_of_particle[np.asarray(particle_mask, bool)]] = True
        return out.reshape(occupancy.shape)

    fixed, driven = on_sites(config.fixed), on_sites(driven_mask(config))
    loads = [(k, load, _sites(lay, load.nodes)) for k, load in enumerate(config.loads)]
    force_loads = [x for x in loads if x[1].kind != "velocity"]
    velocity_loads = [x for x in loads if x[1].kind == "velocity"]

    def masses(params, dtype):
        """[basis] masses (1 kg on empty sites), or the scalar mass."""
        if jnp.ndim(params["mass"]) == 0:
            return jnp.asarray(params["mass"], dtype)
        m = stencil.scalar_to_sub(lay, jnp.broadcast_to(params["mass"], (
            config.n_particles,)).astype(dtype))
        return tuple(jnp.where(occupancy[b], m[b], 1.0) for b in range(4))

    def per_basis(m, b):
        return m[b] if isinstance(m, tuple) else m

    def kick(v, f, m, h):
        # h / m once per basis (a scalar for a scalar mass), not a division per
        # component: on this loop the divisions cost as much as the bond law's.
        scale = [h / per_basis(m, b) for b in range(4)]
        return tuple(tuple(v[b][c] + scale[b] * f[b][c] for c in range(3))
                     for b in range(4))

    def kinematic(params, v):
        if fixed.any():
            v = tuple(tuple(jnp.where(fixed[b], 0.0, x) for x in v[b]) for b in range(4))
        for k, load, sites in velocity_loads:
            amp = params["loads"][k]["amplitude"]
            v = _scatter(v, sites, [amp * float(load.direction[c]) for c in range(3)],
                         "set")
        return v

    def pack(params, state: MechState):
        if not applicable(config, params):
            return state
        def sub(x):
            return None if x is None else stencil._tuples(stencil.to_sub(lay, x))
        return PackedState(sub(state.displacement), sub(state.velocity), sub(state.force),
                           sub(state.damping_force), state.time, state.dissipated,
                           state.external_work,
                           state._replace(displacement=None, velocity=None, force=None,
                                          damping_force=None))

    def unpack(params, s):
        if not isinstance(s, PackedState):
            return s
        def flat(x):
            return None if x is None else stencil.from_sub(lay, x)
        dtype = s.time.dtype
        return s.base._replace(
            displacement=flat(s.displacement), velocity=flat(s.velocity),
            force=flat(s.force), damping_force=flat(s.damping_force), time=s.time,
            dissipated=s.dissipated, external_work=s.external_work,
            elastic=jnp.full((), jnp.nan, dtype))  # the observer recomputes it

    def step(params, s, dt):
        if not isinstance(s, PackedState):
            return flat_step(params, s, dt)
        dtype = s.time.dtype
        m = masses(params, dtype)
        # Kick half a step, drift a full step (seed eqs. 5.19-5.20).
        v_half = kinematic(params, kick(s.velocity, s.force, m, 0.5 * dt))
        disp = tmap(lambda u, v: u + dt * v, s.displacement, v_half)
        dashpots = config.dashpots
        m_sub = list(m) if dashpots and isinstance(m, tuple) else None
        force, damp = stencil.sub_forces(lay, params, disp, v_half if dashpots else None,
                                         m_sub)
        if config.gravity:
            g = params["gravity"]
            force = tuple(
                (row[0], row[1], row[2] - jnp.where(occupancy[b], per_basis(m, b) * g, 0.0))
                for b, row in enumerate(force))
        t_new = s.time + dt
        work = jnp.zeros((), dtype)
        for k, load, sites in force_loads:
            a_old = load_amplitude(load, params["loads"][k], s.time)
            a_new = load_amplitude(load, params["loads"][k], t_new)
            force = _scatter(force, sites, [a_new * float(load.direction[c])
                                            for c in range(3)], "add")
            moved = _moved(disp, s.displacement, sites, load.direction)
            work = work + 0.5 * (a_old + a_new) * moved
        if driven.any():
            # Work done by whatever holds driven nodes on their path (reactions).
            work = work + _tsum(tuple(tuple(
                jnp.where(driven[b], -0.5 * (s.force[b][c] + force[b][c])
                          * (disp[b][c] - s.displacement[b][c]), 0.0)
                for c in range(3)) for b in range(4)))
        velocity = kinematic(params, kick(v_half, force, m, 0.5 * dt))
        dissipated = jnp.zeros((), dtype)
        if damp is not None and s.damping_force is not None:
            # The scheme's exact dashpot work (as in ``integrate.make_step``).
            dissipated = -0.25 * dt * (
                _tsum(tmap(lambda f, a, b: f * (a + b), s.damping_force, s.velocity, v_half))
                + _tsum(tmap(lambda f, a, b: f * (a + b), damp, v_half, velocity)))
        return PackedState(disp, velocity, force, damp, t_new, s.dissipated + dissipated,
                           s.external_work + work, s.base)

    return Stepper(pack, step, unpack)
