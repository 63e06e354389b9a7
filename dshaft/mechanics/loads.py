"""Inertia, applied loads and imposed motion of a mechanics scene (particle arrays).

Static facts (which nodes are fixed or driven, which loads exist) come from the
config; amplitudes, masses and gravity are params.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.mechanics.config import MechConfig


def masses(config: MechConfig, params) -> jax.Array:
    """(N,) particle masses, kg."""
    return jnp.broadcast_to(params["mass"], (config.n_particles,))


def inertia(config: MechConfig, params, dtype) -> jax.Array:
    """(N,) sphere moments of inertia, (2/5) m R^2, kg m^2."""
    radius = jnp.asarray(config.radius, dtype)
    return 0.4 * masses(config, params) * radius**2


def load_amplitude(load, load_params, t):
    """The force per node of a force load at time t, N (along ``load.direction``)."""
    amp = load_params["amplitude"]
    if load.kind == "half_sine":
        dur = load_params["duration"]
        amp = amp * jnp.where((t >= 0) & (t <= dur), jnp.sin(jnp.pi * t / dur), 0.0)
    return amp


def force_loads(config: MechConfig) -> list:
    """(k, load) of the force loads (not prescribed velocities), static."""
    return [(k, load) for k, load in enumerate(config.loads) if load.kind != "velocity"]


def load_forces(config: MechConfig, params, t, dtype) -> jax.Array:
    """Applied force loads at time t, (N, 3)."""
    total = jnp.zeros((config.n_particles, 3), dtype)
    for k, load in force_loads(config):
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
