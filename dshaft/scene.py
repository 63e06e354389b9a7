"""Scene = (config: static, params: differentiable pytree, state: evolving pytree).

``Config`` is everything that fixes shapes or control flow: the lattice, which physics
is on, the contact law, which nodes are fixed. It is frozen and hashable (by a digest
of its arrays), so that ``jit`` treats it as static and caches one compiled step per
distinct scene layout. ``params`` is a plain dict of floats or arrays: every number a
user might calibrate or invert, and the only thing ``jax.grad`` differentiates.
``state`` is the simulation state (a ``MechState`` for mechanics; thermal scenes have
their own state type in ``dshaft.thermal``).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.errors import InputError


def _digest(value) -> str:
    """A stable content hash of nested numpy arrays, tuples and scalars."""
    h = hashlib.sha1()

    def feed(v):
        if isinstance(v, np.ndarray):
            h.update(str((v.dtype, v.shape)).encode())
            h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, (tuple, list)):
            h.update(b"(")
            for x in v:
                feed(x)
            h.update(b")")
        elif dataclasses.is_dataclass(v):
            for f in dataclasses.fields(v):
                if f.name != "_key":
                    feed(getattr(v, f.name))
        else:
            h.update(repr(v).encode())

    feed(value)
    return h.hexdigest()


class StaticArrays:
    """Mixin: frozen dataclasses holding numpy arrays, hashed by content."""

    def _content_key(self) -> str:
        key = self.__dict__.get("_key")
        if key is None:
            key = _digest(self)
            object.__setattr__(self, "_key", key)
        return key

    def __hash__(self):
        return hash(self._content_key())

    def __eq__(self, other):
        return type(self) is type(other) and self._content_key() == other._content_key()


@dataclasses.dataclass(frozen=True, eq=False)
class Load(StaticArrays):
    """An applied load on a set of nodes (static part; amplitudes live in params).

    kind: "constant" (force, N per node), "half_sine" (force pulse
      ``A sin(pi t / T)`` for ``0 <= t <= T``, N per node) or "velocity" (prescribed
      velocity, m/s, the nodes move kinematically).
    nodes: node indices. direction: unit vector (3,).
    The amplitude ``A`` and duration ``T`` are ``params["loads"][k]``.
    """

    kind: str
    nodes: np.ndarray
    direction: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "nodes", np.asarray(self.nodes, np.int32))


@dataclasses.dataclass(frozen=True, eq=False)
class MechConfig(StaticArrays):
    """Static description of a mechanics scene.

    Attributes:
      builder: the scene builder's name; ``builder_args`` its keyword arguments
        (kept for provenance in saved files).
      reference: (N, 3) float64 reference positions, m. Particle positions are
        ``reference + displacement`` so that float32 keeps small displacements.
      radius: (N,) float64 particle radii, m.
      fixed: (N,) bool, nodes held in place.
      bond_i, bond_j, bond_vector: the bond table (see ``dshaft.lattice``).
      contact: unbonded contact law, "none", "linear" or "hertz".
      dashpots: normal dashpots are compiled in (false for undamped scenes;
        ``with_params(damping=...)`` turns them on).
      shear: tangential springs on (ks > 0 somewhere).
      rotations: rotational degrees of freedom integrated (tangential forces exist).
      friction: Coulomb cap on tangential forces.
      breakage: bonds break beyond the tension cut-off ``eps_max``.
      gravity: gravity along -z is applied.
      loads: applied loads.
      neighbour_capacity: slots per particle for unbonded contacts (0 = automatic).
      lattice_spacing: nominal spacing d for lattice scenes, m (0 otherwise).
      orientation: lattice orientation string ("100", "111" or "").
    """

    builder: str
    builder_args: tuple
    reference: np.ndarray
    radius: np.ndarray
    fixed: np.ndarray
    bond_i: np.ndarray
    bond_j: np.ndarray
    bond_vector: np.ndarray
    contact: str = "none"
    dashpots: bool = True
    shear: bool = False
    rotations: bool = False
    friction: bool = False
    breakage: bool = False
    gravity: bool = False
    loads: tuple = ()
    neighbour_capacity: int = 0
    lattice_spacing: float = 0.0
    orientation: str = ""
    kind: str = "mechanics"

    def __post_init__(self):
        # int32 indices work the same with and without jax_enable_x64.
        for name in ("bond_i", "bond_j"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), np.int32))

    @property
    def n_particles(self) -> int:
        return int(self.reference.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bond_i.shape[0])


class MechState(NamedTuple):
    """Evolving state of a mechanics scene (SI units).

    displacement, velocity, force: (N, 3) from the reference positions; ``force`` is
    the total force of the last evaluation (velocity Verlet keeps it).
    angular_velocity, torque: (N, 3), or None without rotations.
    bond_intact: (B,) bool. bond_shear: (B, 3) tangential spring extension, or None.
    contacts: the unbonded-contact state (``dshaft.contacts.ContactState``) or None.
    time: seconds. dissipated: work dissipated by damping and friction, J.
    external_work: work done on the system by loads and prescribed motion, J.
    elastic: elastic energy stored in bonds and contacts at the last evaluation, J.
    damping_force: (N, 3) bond dashpot force of the last evaluation (kept so that
      the dissipated work is the scheme's exact discrete work), or None.
    """

    displacement: jax.Array
    velocity: jax.Array
    force: jax.Array
    angular_velocity: Any
    torque: Any
    bond_intact: jax.Array
    bond_shear: Any
    contacts: Any
    time: jax.Array
    dissipated: jax.Array
    external_work: jax.Array
    elastic: jax.Array
    damping_force: Any = None


# Parameters a mechanics scene may carry, with what they mean; ``with_params``
# suggests from this list.
MECH_PARAMS = {
    "mass": "particle masses, kg, scalar or (N,)",
    "kn": "normal stiffness, N/m, scalar or (B,) per bond",
    "ks": "shear stiffness, N/m, scalar or (B,) per bond",
    "damping": "damping ratio zeta of the normal dashpot (seed eq. 5.28)",
    "friction": "Coulomb friction coefficient f",
    "eps_max": "bond tension cut-off, m (seed eq. 5.26)",
    "gravity": "gravitational acceleration along -z, m/s^2",
    "youngs": "Young's modulus for Hertz contacts, Pa",
    "poisson": "Poisson ratio for Hertz contacts",
    "loads": "list of {amplitude, duration} per applied load",
}


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class Scene:
    """A scene: static ``config``, differentiable ``params`` and initial ``state``.

    Scenes are pytrees whose leaves are the params and state; the config is static
    auxiliary data. ``scene.with_params(kn=...)`` returns a new scene.
    """

    config: Any
    params: dict
    state: Any

    def tree_flatten(self):
        return (self.params, self.state), self.config

    @classmethod
    def tree_unflatten(cls, config, children):
        return cls(config, *children)

    def with_params(self, **updates) -> "Scene":
        """A copy with some params replaced; unknown names raise with a suggestion."""
        unknown = [k for k in updates if k not in self.params]
        if unknown:
            name = unknown[0]
            close = difflib.get_close_matches(name, list(self.params), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(
                f"unknown parameter {name!r} for a {self.config.builder} scene{hint} "
                f"(valid: {', '.join(sorted(self.params))})"
            )
        params = dict(self.params)
        params.update(updates)
        config = self.config
        if "damping" in updates and getattr(config, "dashpots", True) is False:
            config = dataclasses.replace(config, dashpots=True)
        return dataclasses.replace(self, config=config, params=params)

    def with_state(self, state) -> "Scene":
        return dataclasses.replace(self, state=state)

    @property
    def n_particles(self) -> int:
        return self.config.n_particles


def position(config: MechConfig, state: MechState) -> jax.Array:
    """Absolute positions ``reference + displacement``, (N, 3)."""
    return jnp.asarray(config.reference, state.displacement.dtype) + state.displacement


def default_dtype():
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
