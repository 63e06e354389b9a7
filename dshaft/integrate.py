"""The mechanics step: forces of the physics a scene enables, velocity Verlet.

``make_step(config)`` returns ``Simulator(init, step)``. The step is the central-
difference scheme of seed eqs. 5.19-5.20 in its velocity-Verlet form (one force
evaluation per step; velocity-dependent forces see the half-step velocity, as in
LAMMPS/LIGGGHTS). Physics the config does not enable is not traced at all: no
rotation arrays without tangential forces, no neighbour list without unbonded
contacts, no breakage test without a tension cut-off.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import stencil
from dshaft.contacts.bonds import bond_forces
from dshaft.scene import MechConfig, MechState


class Simulator(NamedTuple):
    init: Callable  # (params, state) -> state with forces evaluated
    step: Callable  # (params, state, dt) -> state
    # What a time loop should run: ``dshaft.packed.Stepper`` (set by
    # ``dshaft.simulate.simulator``); ``step`` itself when None.
    stepper: Any = None


class Forces(NamedTuple):
    force: jax.Array
    torque: jax.Array | None
    bond_intact: jax.Array
    bond_shear: jax.Array | None
    contacts: object
    dissipated: jax.Array  # J in this step (friction slip; dashpots without ``damping``)
    elastic: jax.Array  # J stored
    damping: jax.Array | None = None  # (N, 3) bond dashpot forces, for exact work


def masses(config: MechConfig, params) -> jax.Array:
    return jnp.broadcast_to(params["mass"], (config.n_particles,))


def inertia(config: MechConfig, params, dtype) -> jax.Array:
    """Sphere moment of inertia, (2/5) m R^2."""
    radius = jnp.asarray(config.radius, dtype)
    return 0.4 * masses(config, params) * radius**2


def load_amplitude(load, load_params, t):
    """The force per node of a force load at time t, N (along ``load.direction``)."""
    amp = load_params["amplitude"]
    if load.kind == "half_sine":
        dur = load_params["duration"]
        amp = amp * jnp.where((t >= 0) & (t <= dur), jnp.sin(jnp.pi * t / dur), 0.0)
    return amp


def load_forces(config: MechConfig, params, t, dtype) -> jax.Array:
    """Applied force loads at time t, (N, 3)."""
    total = jnp.zeros((config.n_particles, 3), dtype)
    for k, load in enumerate(config.loads):
        if load.kind == "velocity":
            continue
        vec = load_amplitude(load, params["loads"][k], t) * jnp.asarray(load.direction, dtype)
        total = total.at[load.nodes].add(vec)
    return total


def kinematic_velocity(config: MechConfig, params, velocity) -> jax.Array:
    """Velocities with fixed nodes at rest and prescribed-velocity nodes imposed."""
    dtype = velocity.dtype
    if np.any(config.fixed):  # static: a scene without fixed nodes pays nothing
        velocity = jnp.where(jnp.asarray(config.fixed)[:, None], 0.0, velocity)
    for k, load in enumerate(config.loads):
        if load.kind == "velocity":
            v = params["loads"][k]["amplitude"] * jnp.asarray(load.direction, dtype)
            velocity = velocity.at[load.nodes].set(v)
    return velocity


def driven_mask(config: MechConfig) -> np.ndarray:
    """(N,) bool, nodes whose motion is imposed (fixed or prescribed velocity)."""
    mask = np.array(config.fixed, bool)
    for load in config.loads:
        if load.kind == "velocity":
            mask[load.nodes] = True
    return mask


def lazy_elastic(config: MechConfig, params) -> bool:
    """Whether the step leaves the bond energy to ``energies`` (static): on the
    stencil path it is a third of the step's cost and only samples need it."""
    return bool(config.n_bonds) and stencil.applicable(config) and stencil.supports(
        config, params)


def compute_forces(config: MechConfig, params, disp, vel, omega, state, dt,
                   elastic_energy: bool = True) -> Forces:
    """All internal and body forces at displacement ``disp``, velocity ``vel``.

    ``elastic_energy=False`` lets the stencil path skip the stored bond energy
    (``elastic`` then holds NaN; ``energies`` recomputes it)."""
    dtype = disp.dtype
    mass = masses(config, params)
    force = jnp.zeros_like(disp)
    torque = jnp.zeros_like(disp) if config.rotations else None
    dissipated = jnp.zeros((), dtype)
    elastic = jnp.zeros((), dtype)
    damping = None
    intact, shear, contacts = state.bond_intact, state.bond_shear, state.contacts
    use_stencil = stencil.applicable(config) and stencil.supports(config, params)
    if config.n_bonds and use_stencil:
        # Regular lattice: slices on a dense grid instead of gathers (dshaft.stencil).
        out = stencil.bond_forces(config, params, disp, vel, mass, energy=elastic_energy)
        force, damping = force + out.force, out.damping
        elastic = elastic + out.energy if elastic_energy else jnp.full((), jnp.nan, dtype)
    elif config.n_bonds:
        out = bond_forces(config, params, disp, vel, omega, intact, shear, mass, dt)
        force = force.at[config.bond_i].add(out.force_i)
        force = force.at[config.bond_j].add(-out.force_i)
        if out.damping_i is not None:
            damping = jnp.zeros_like(disp).at[config.bond_i].add(out.damping_i)
            damping = damping.at[config.bond_j].add(-out.damping_i)
        if config.rotations:
            torque = torque.at[config.bond_i].add(out.torque_i)
            torque = torque.at[config.bond_j].add(out.torque_j)
        intact, shear = out.intact, out.shear
        dissipated, elastic = dissipated + out.dissipated, elastic + out.energy
    if config.contact != "none":
        from dshaft.contacts.unbonded import contact_forces

        pos = jnp.asarray(config.reference, dtype) + disp
        f_c, t_c, contacts, diss_c, e_c = contact_forces(
            config, params, pos, vel, omega, contacts, mass, dt
        )
        force = force + f_c
        if config.rotations:
            torque = torque + t_c
        dissipated, elastic = dissipated + diss_c, elastic + e_c
    if config.gravity:
        force = force.at[:, 2].add(-mass * params["gravity"])
    return Forces(force, torque, intact, shear, contacts, dissipated, elastic, damping)


def make_step(config: MechConfig) -> Simulator:
    """The jit-able (init, step) pair for a mechanics scene."""
    driven = driven_mask(config)
    has_loads = any(load.kind != "velocity" for load in config.loads)

    def init(params, state: MechState) -> MechState:
        dtype = state.displacement.dtype
        vel = kinematic_velocity(config, params, state.velocity)
        f = compute_forces(
            config, params, state.displacement, vel, state.angular_velocity, state,
            jnp.zeros((), dtype),
        )
        ext = load_forces(config, params, state.time, dtype) if has_loads else 0.0
        return state._replace(
            velocity=vel,
            force=f.force + ext,
            torque=f.torque,
            bond_intact=f.bond_intact,
            bond_shear=f.bond_shear,
            contacts=f.contacts,
            elastic=f.elastic,
            damping_force=f.damping,
        )

    def step(params, state: MechState, dt) -> MechState:
        dtype = state.displacement.dtype
        mass = masses(config, params)[:, None]
        free = ~driven[:, None]
        # Kick half a step, drift a full step (seed eqs. 5.19-5.20).
        v_half = state.velocity + 0.5 * dt * state.force / mass
        v_half = kinematic_velocity(config, params, v_half)
        disp = state.displacement + dt * v_half
        w_half = None
        if config.rotations:
            inert = inertia(config, params, dtype)[:, None]
            w_half = state.angular_velocity + 0.5 * dt * state.torque / inert
            w_half = jnp.where(driven[:, None], 0.0, w_half)
        # Forces at the new positions; dashpots see the half-step velocity.
        f = compute_forces(config, params, disp, v_half, w_half, state, dt,
                           elastic_energy=not lazy_elastic(config, params))
        t_new = state.time + dt
        force = f.force
        work = jnp.zeros((), dtype)
        if has_loads:
            ext_old = load_forces(config, params, state.time, dtype)
            ext_new = load_forces(config, params, t_new, dtype)
            force = force + ext_new
            work = work + jnp.sum(0.5 * (ext_old + ext_new) * (disp - state.displacement))
        if driven.any():
            # Work done by whatever holds driven nodes on their path (reactions).
            reaction = -0.5 * (state.force + force)
            work = work + jnp.sum(jnp.where(~free, reaction * (disp - state.displacement),
                                            0.0))
        # Kick the second half step.
        velocity = kinematic_velocity(config, params, v_half + 0.5 * dt * force / mass)
        dissipated = f.dissipated
        if f.damping is not None and state.damping_force is not None:
            # The scheme's exact work of the dashpots on the kinetic energy: each
            # half kick with force F moves v by h F / 2m, doing (h/4) F.(v_a + v_b).
            dissipated = dissipated - 0.25 * dt * (
                jnp.sum(state.damping_force * (state.velocity + v_half))
                + jnp.sum(f.damping * (v_half + velocity))
            )
        omega = None
        if config.rotations:
            omega = w_half + 0.5 * dt * f.torque / inert
            omega = jnp.where(driven[:, None], 0.0, omega)
        return MechState(
            displacement=disp,
            velocity=velocity,
            force=force,
            angular_velocity=omega,
            torque=f.torque,
            bond_intact=f.bond_intact,
            bond_shear=f.bond_shear,
            contacts=f.contacts,
            time=t_new,
            dissipated=state.dissipated + dissipated,
            external_work=state.external_work + work,
            elastic=f.elastic,
            damping_force=f.damping,
        )

    return Simulator(init, step)


def energies(config: MechConfig, params, state: MechState) -> dict:
    """Energy terms (seed eqs. 5.29-5.30), J. ``total`` closes the balance:
    kinetic + rotational + elastic + gravitational + dissipated - external work."""
    dtype = state.displacement.dtype
    mass = masses(config, params)
    kinetic = 0.5 * jnp.sum(mass[:, None] * state.velocity**2)
    rotational = jnp.zeros((), dtype)
    if config.rotations:
        inert = inertia(config, params, dtype)
        rotational = 0.5 * jnp.sum(inert[:, None] * state.angular_velocity**2)
    gravitational = jnp.zeros((), dtype)
    if config.gravity:
        z = jnp.asarray(config.reference[:, 2], dtype) + state.displacement[:, 2]
        gravitational = jnp.sum(mass * params["gravity"] * z)
    elastic = state.elastic
    if lazy_elastic(config, params):
        # The stencil step does not store it (``make_step``): the same law at the
        # same displacement, evaluated here only where it is observed.
        elastic = stencil.elastic_energy(config, params, state.displacement)
    total = (
        kinetic + rotational + elastic + gravitational + state.dissipated
        - state.external_work
    )
    return {
        "kinetic": kinetic,
        "rotational": rotational,
        "elastic": elastic,
        "gravitational": gravitational,
        "dissipated": state.dissipated,
        "external": state.external_work,
        "total": total,
    }
