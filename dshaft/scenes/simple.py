"""The simple mechanics scenes: ``ball_stack``, ``ball_chain``, ``fcc_block``,
``binary_collision``; loads are added with ``with_load``.

Each returns a ``Scene`` ready for ``dshaft.run`` / ``dshaft.relax``, its params
filled from the parameter schema (``dshaft.mechanics.terms``). Particle 0 is the
bottom; z is up.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from dshaft import checks, lattice, memory
from dshaft.contacts.kinematics import damping_ratio_from_restitution
from dshaft.errors import InputError
from dshaft.mechanics.config import Load, MechConfig, initial_state
from dshaft.mechanics.terms import scene_params
from dshaft.scene import Scene

# The functions that build a scene from keyword arguments (what a TOML file names).
BUILDERS = ("ball_stack", "ball_chain", "fcc_block", "binary_collision")


# (one compiled program for the formula, not one per operation run eagerly)
_damping_ratio = jax.jit(damping_ratio_from_restitution)


def _zeta(e: float) -> float:
    return float(_damping_ratio(np.float64(e)))


def _args(**kwargs):
    return tuple(sorted((k, repr(v)) for k, v in kwargs.items()))


def ball_stack(n_balls: int = 9, diameter: float = 1.0, mass: float = 1.5708,
               kn: float = 4000.0, restitution: float = 1.0, gravity: float = 9.81) -> Scene:
    """The seed's stack (Fig. 5.6): balls on the z axis, ball 0 fixed at the origin.

    Ball i sits at z = i * diameter, touching its neighbours with no initial force.
    Contacts are unbonded linear spring-dashpots (compression only, separate freely).
    """
    _count("n_balls", n_balls, 2)
    checks.scalars(diameter=diameter, mass=mass, kn=kn, restitution=restitution,
                   gravity=gravity)
    checks.positive("diameter", diameter, "m")
    checks.positive("mass", mass, "kg")
    checks.positive("kn", kn, "N/m")
    checks.restitution(restitution)
    checks.non_negative("gravity", gravity, "m/s^2")
    n = int(n_balls)
    memory.require(f"a stack of {n} balls", memory.lattice_bytes(0, n, 0),
                   memory.host_available(), "host memory to lay out", "use fewer balls")
    ref = np.zeros((n, 3))
    ref[:, 2] = diameter * np.arange(n)
    fixed = np.zeros(n, bool)
    fixed[0] = True
    empty_i = np.zeros(0, np.int64)
    config = MechConfig(
        builder="ball_stack",
        builder_args=_args(n_balls=n, diameter=diameter, mass=mass, kn=kn,
                           restitution=restitution, gravity=gravity),
        reference=ref,
        radius=np.full(n, 0.5 * diameter),
        fixed=fixed,
        bond_i=empty_i,
        bond_j=empty_i,
        bond_vector=np.zeros((0, 3)),
        contact="linear",
        dashpots=restitution < 1.0,
        gravity=gravity > 0,
    )
    params = scene_params(mass=mass, kn=kn, damping=_zeta(restitution), gravity=gravity)
    return Scene(config, params, initial_state(n, 0))


def ball_chain(n_balls: int = 100, spacing: float = 1.0, mass: float = 1.5708,
               kn: float = 4000.0, restitution: float = 0.3,
               impulse_velocity: float = 1.0) -> Scene:
    """The seed's 1D wave case (Fig. 5.9): a bonded chain along z, ball 0 fixed.

    Neighbours are joined by linear visco-elastic bonds; the top ball (n - 1) starts
    with ``impulse_velocity`` towards the chain (-z). No gravity.
    """
    _count("n_balls", n_balls, 2)
    checks.scalars(spacing=spacing, mass=mass, kn=kn, restitution=restitution,
                   impulse_velocity=impulse_velocity)
    checks.positive("spacing", spacing, "m")
    checks.positive("mass", mass, "kg")
    checks.positive("kn", kn, "N/m")
    checks.restitution(restitution)
    if not np.isfinite(impulse_velocity):
        raise InputError(f"impulse_velocity={impulse_velocity!r} must be finite (m/s)")
    n = int(n_balls)
    lat = lattice.chain(n, spacing)
    fixed = np.zeros(n, bool)
    fixed[0] = True
    velocity = np.zeros((n, 3))
    velocity[-1, 2] = -impulse_velocity
    config = MechConfig(
        builder="ball_chain",
        builder_args=_args(n_balls=n, spacing=spacing, mass=mass, kn=kn,
                           restitution=restitution, impulse_velocity=impulse_velocity),
        reference=lat.position,
        radius=np.full(n, 0.5 * spacing),
        fixed=fixed,
        bond_i=lat.bond_i,
        bond_j=lat.bond_j,
        bond_vector=lat.bond_vector,
        dashpots=restitution < 1.0,
        lattice_spacing=float(spacing),
    )
    params = scene_params(mass=mass, kn=kn, damping=_zeta(restitution))
    return Scene(config, params, initial_state(n, lat.n_bonds, velocity))


def _count(name, value, minimum: int) -> int:
    """An integer >= minimum, or InputError (bools and non-integral floats too)."""
    try:
        ok = not isinstance(value, bool) and float(value) == int(value) >= minimum
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise InputError(f"{name}={value!r} must be an integer >= {minimum}")
    return int(value)


def _triple(name, value) -> tuple:
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if len(items) != 3 or isinstance(value, (str, dict)):
        raise InputError(f"{name}={value!r} must be three values, one per axis x, y, z")
    return items


def _fixed_nodes(fixed, position, spacing) -> np.ndarray:
    n = position.shape[0]
    if fixed is None or (isinstance(fixed, str) and fixed == "none"):
        return np.zeros(n, bool)
    if isinstance(fixed, str):
        checks.choice("fixed", fixed, ["bottom", "top", "none"])
        z = position[:, 2]
        tol = 0.25 * spacing
        return z < z.min() + tol if fixed == "bottom" else z > z.max() - tol
    mask = np.zeros(n, bool)
    try:
        index = np.asarray(fixed, float).reshape(-1)
    except (TypeError, ValueError):
        index = np.array([np.nan])
    if index.size and not (np.all(index == np.round(index)) and index.min() >= 0
                           and index.max() < n):
        raise InputError(f"fixed={fixed!r} must be 'bottom', 'top', 'none' or node "
                         f"indices in [0, {n - 1}]")
    mask[index.astype(np.int64)] = True
    return mask


def fcc_block(cells=(4, 4, 4), spacing: float = 0.05, density: float = 2400.0,
              kn: float = 1e7, ks: float = 0.0, restitution: float = 1.0,
              gravity: float = 0.0, fixed="bottom", orientation: str = "100",
              periodic=(False, False, False), rotations: bool | None = None,
              eps_max: float | None = None, friction: float | None = None) -> Scene:
    """A bonded FCC block (12 bonds per interior node), low corner at the origin.

    Node mass = density x node volume (d^3/sqrt 2). ``fixed``: "bottom", "top",
    "none" or node indices. ``orientation`` "111" puts [111] along z. ``periodic``
    wraps bonds across the chosen axes. ``rotations`` defaults to ks > 0.
    ``eps_max`` (m) turns on breakage; ``friction`` caps the shear springs.
    """
    checks.scalars(spacing=spacing, density=density, kn=kn, ks=ks,
                   restitution=restitution, gravity=gravity)
    checks.positive("spacing", spacing, "m")
    checks.positive("density", density, "kg/m^3")
    checks.positive("kn", kn, "N/m")
    checks.non_negative("ks", ks, "N/m")
    checks.restitution(restitution)
    checks.non_negative("gravity", gravity, "m/s^2")
    checks.choice("orientation", orientation, ["100", "110", "111"])
    if eps_max is not None:
        checks.positive("eps_max", eps_max, "m")
    if friction is not None:
        checks.non_negative("friction", friction)
    cells = tuple(_count("cells", c, 1) for c in _triple("cells", cells))
    periodic = tuple(bool(p) for p in _triple("periodic", periodic))
    lat = lattice.fcc_box(cells, spacing, orientation, periodic)
    mass = density * lat.node_volume
    shear = bool(np.any(np.asarray(ks) > 0))
    rot = shear if rotations is None else bool(rotations)
    config = MechConfig(
        builder="fcc_block",
        builder_args=_args(cells=tuple(cells), spacing=spacing, density=density, kn=kn,
                           ks=ks, restitution=restitution, gravity=gravity,
                           fixed=fixed if isinstance(fixed, str) else "indices",
                           orientation=orientation, periodic=tuple(periodic)),
        reference=lat.position,
        radius=np.full(lat.n_nodes, 0.5 * spacing),
        fixed=_fixed_nodes(fixed, lat.position, spacing),
        bond_i=lat.bond_i,
        bond_j=lat.bond_j,
        bond_vector=lat.bond_vector,
        dashpots=restitution < 1.0,
        shear=shear,
        rotations=rot,
        friction=friction is not None,
        breakage=eps_max is not None,
        gravity=gravity > 0,
        lattice_spacing=float(spacing),
        orientation=orientation,
    )
    params = scene_params(
        mass=mass, kn=kn, ks=ks, damping=_zeta(restitution),
        friction=0.0 if friction is None else friction,
        eps_max=np.inf if eps_max is None else eps_max, gravity=gravity,
    )
    return Scene(config, params, initial_state(lat.n_nodes, lat.n_bonds, None, shear, rot))


def contact_damping(contact: str, restitution: float, kn, youngs, poisson) -> float:
    """The damping ratio of an unbonded contact law for ``restitution``, after
    checking the law's own parameters: "linear" needs ``kn`` (exact, 5.28);
    "hertz" ``youngs``/``poisson`` (the LIGGGHTS mapping sqrt(5/6) zeta(e))."""
    checks.choice("contact", contact, ["hertz", "linear"])
    checks.restitution(restitution)
    if contact == "linear":
        if kn is None:
            raise InputError("contact='linear' needs kn (N/m), e.g. kn=1e5")
        checks.positive("kn", kn, "N/m")
        return _zeta(restitution)
    checks.positive("youngs", youngs, "Pa")
    checks.in_range("poisson", poisson, -1.0, 0.5, low_open=True, high_open=True)
    return float(np.sqrt(5.0 / 6.0)) * _zeta(restitution)


def binary_collision(radius: float = 0.01, density: float = 2500.0, velocity: float = 1.0,
                     contact: str = "hertz", youngs: float = 7e10, poisson: float = 0.22,
                     restitution: float = 1.0, kn: float | None = None) -> Scene:
    """Two unbonded spheres on the z axis, just touching, approaching head-on.

    Particle 0 is below (z = 0, moving +velocity/2), particle 1 at z = 2 radius
    (moving -velocity/2). ``contact`` "hertz" uses ``youngs``/``poisson``; "linear"
    needs ``kn``. For linear contacts the damping ratio follows exactly from the
    restitution (5.28); for Hertz it starts from the LIGGGHTS mapping
    sqrt(5/6) zeta(e), which is approximate: ``calibration.fit_restitution``
    makes it exact.
    """
    checks.scalars(radius=radius, density=density, velocity=velocity,
                   restitution=restitution)
    if contact == "hertz":
        checks.scalars(youngs=youngs, poisson=poisson)
    checks.positive("radius", radius, "m")
    checks.positive("density", density, "kg/m^3")
    checks.positive("velocity", velocity, "m/s")
    zeta = contact_damping(contact, restitution, kn, youngs, poisson)
    mass = density * 4.0 / 3.0 * np.pi * radius**3
    ref = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0 * radius]])
    vel = np.array([[0.0, 0.0, 0.5 * velocity], [0.0, 0.0, -0.5 * velocity]])
    empty_i = np.zeros(0, np.int64)
    config = MechConfig(
        builder="binary_collision",
        builder_args=_args(radius=radius, density=density, velocity=velocity,
                           contact=contact, youngs=youngs, poisson=poisson,
                           restitution=restitution, kn=kn),
        reference=ref,
        radius=np.full(2, float(radius)),
        fixed=np.zeros(2, bool),
        bond_i=empty_i,
        bond_j=empty_i,
        bond_vector=np.zeros((0, 3)),
        contact=contact,
        dashpots=restitution < 1.0,
    )
    params = scene_params(mass=mass, kn=0.0 if kn is None else kn, damping=zeta,
                          youngs=youngs, poisson=poisson)
    return Scene(config, params, initial_state(2, 0, vel))


def with_load(scene: Scene, kind: str, nodes, direction=(0.0, 0.0, -1.0),
              amplitude: float = 1.0, duration: float = 0.0) -> Scene:
    """A copy of a mechanics scene with one more applied load.

    kind "constant" (force per node, N), "half_sine" (pulse ``amplitude sin(pi t /
    duration)``, N per node) or "velocity" (prescribed velocity, m/s). ``nodes``:
    indices, or "top"/"bottom" (the top/bottom layer).
    """
    checks.choice("kind", kind, ["constant", "half_sine", "velocity"])
    config = scene.config
    if isinstance(nodes, str):
        checks.choice("nodes", nodes, ["top", "bottom"])
        z = config.reference[:, 2]
        tol = 0.25 * (config.lattice_spacing or 2 * config.radius.max())
        mask = z > z.max() - tol if nodes == "top" else z < z.min() + tol
        nodes = np.nonzero(mask)[0]
    nodes = np.asarray(nodes, np.int64).reshape(-1)
    if nodes.size == 0 or nodes.min() < 0 or nodes.max() >= config.n_particles:
        raise InputError(
            f"load nodes must be indices in [0, {config.n_particles - 1}]"
        )
    direction = np.asarray(direction, float)
    norm = np.linalg.norm(direction)
    if direction.shape != (3,) or not norm > 0:
        raise InputError(f"direction={direction.tolist()} must be a non-zero 3-vector")
    if kind == "half_sine":
        checks.positive("duration", duration, "s")
    load = Load(kind=kind, nodes=nodes, direction=direction / norm)
    config = dataclasses.replace(config, loads=config.loads + (load,))
    params = dict(scene.params)
    params["loads"] = list(params["loads"]) + [
        {"amplitude": np.float64(amplitude), "duration": np.float64(duration)}
    ]
    return Scene(config, params, scene.state)
