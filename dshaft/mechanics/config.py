"""Static and evolving data of a mechanics scene: ``MechConfig``, ``MechState``, ``Load``.

``MechConfig`` is everything that fixes shapes or control flow (the lattice, which
physics is on, the contact law, which nodes are fixed); it is frozen and hashed by
content (``dshaft.scene.StaticArrays``), so ``jit`` treats it as static.
``MechState`` is what evolves. The differentiable numbers are the scene's
``params``, declared in ``dshaft.mechanics.terms``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.scene import StaticArrays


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
      viscous: the per-node dashpots to the ground, force ``-params["viscous"] * v``
        per component, are compiled in (absorbing boundaries, a pile's shaft
        dashpots; ``with_params(viscous=...)`` turns them on). They are part of the
        dashpot force (``MechState.damping_force``), so their work is dissipated.
      ground: the per-node springs to the reference position, force
        ``-params["ground_stiffness"] * u`` per component, are compiled in (Winkler
        springs, toe springs; ``with_params(ground_stiffness=...)`` turns them on).
        Their energy ``k u^2 / 2`` counts as elastic.
      thermal_strain: the bonds' rest lengths carry the thermal strain
        ``params["expansion"] * params["temperature_change"]`` (``with_params`` of
        either turns it on; ``dshaft.contacts.bonds``).
      loads: applied loads.
      neighbour_capacity: slots per particle for unbonded contacts (0 = automatic).
      lattice_spacing: nominal spacing d for lattice scenes, m (0 otherwise).
      orientation: lattice orientation string ("100", "111" or "").
      model: None, or the scene's own parametrisation (a hashable ``SceneModel``,
        e.g. a shaft in soil): ``params`` then hold its numbers (materials, defect
        depths) and ``model.engine_params(params)`` derives, inside the traced run,
        the arrays the engine reads (``kn``, ``mass``, ...); see ``engine_params``.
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
    viscous: bool = False
    ground: bool = False
    thermal_strain: bool = False
    loads: tuple = ()
    neighbour_capacity: int = 0
    lattice_spacing: float = 0.0
    orientation: str = ""
    model: Any = None

    def __post_init__(self):
        # int32 indices work the same with and without jax_enable_x64.
        for name in ("bond_i", "bond_j"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), np.int32))

    @property
    def n_particles(self) -> int:
        return int(self.reference.shape[0])

    def param_unit(self, name: str) -> str:
        """The SI unit of a stored parameter; a load's amplitude is a force per node
        (N) or, for a prescribed velocity, m/s, and its duration s."""
        head, _, field = name.rpartition(".")
        if head.startswith("loads[") and head.endswith("]"):
            if field == "duration":
                return "s"
            kind = self.loads[int(head[len("loads["):-1])].kind
            return "m/s" if kind == "velocity" else "N"
        if self.model is not None and name.rsplit(".", 1)[-1] in self.model.units:
            return self.model.units[name.rsplit(".", 1)[-1]]
        return super().param_unit(name)

    def updated(self, updates: dict):
        """(config, updates) for ``scene.with_params(**updates)``: a scene model
        checks and normalises its own parameters (a list of ``Defect`` records
        becomes its dicts, and the static kinds go into the model); the engine's
        own parameters are checked against their schema entries (shape, limit)."""
        config = self
        if self.model is not None:
            model, updates = self.model.update(updates)
            config = dataclasses.replace(self, model=model)
        else:
            from dshaft.mechanics.terms import check_params

            check_params(updates, self.n_particles, self.n_bonds)
        return config.for_params(updates), updates

    def for_params(self, names) -> "MechConfig":
        """Setting a parameter whose schema entry ``enables`` a flag switches it on
        (``damping`` on an undamped scene compiles the dashpots in)."""
        from dshaft import params as schema

        table = schema.schema("mechanics")
        flags = {table[n].enables for n in names if n in table and table[n].enables}
        off = {f: True for f in flags if not getattr(self, f)}
        return dataclasses.replace(self, **off) if off else self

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
    damping_force: (N, 3) dashpot force of the last evaluation, bond dashpots and
      viscous foundation (kept so that the dissipated work is the scheme's exact
      discrete work), or None without either.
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


def initial_state(n: int, n_bonds: int, velocity=None, shear: bool = False,
                  rotations: bool = False) -> MechState:
    """A scene at rest in its reference configuration (float64 numpy): ``n``
    particles, ``n_bonds`` intact bonds, ``velocity`` (N, 3) m/s or None for zero;
    ``shear`` adds the (B, 3) bond shear springs, ``rotations`` the angular
    velocities and torques. What builders (and hand-made scenes) start from."""
    zeros = np.zeros((n, 3))
    return MechState(
        displacement=zeros,
        velocity=zeros.copy() if velocity is None else np.asarray(velocity, float),
        force=zeros.copy(),
        angular_velocity=zeros.copy() if rotations else None,
        torque=zeros.copy() if rotations else None,
        bond_intact=np.ones(n_bonds, bool),
        bond_shear=np.zeros((n_bonds, 3)) if shear else None,
        contacts=None,
        time=np.float64(0.0),
        dissipated=np.float64(0.0),
        external_work=np.float64(0.0),
        elastic=np.float64(0.0),
    )


def engine_params(config: MechConfig, params: dict) -> dict:
    """The parameters the engine reads (``kn``, ``mass``, ``loads``, ...): ``params``
    themselves, or what the scene's model derives from them (traced, so gradients
    reach the model's own numbers)."""
    return params if config.model is None else config.model.engine_params(params)


def position(config: MechConfig, state: MechState) -> jax.Array:
    """Absolute positions ``reference + displacement``, (N, 3)."""
    return jnp.asarray(config.reference, state.displacement.dtype) + state.displacement
