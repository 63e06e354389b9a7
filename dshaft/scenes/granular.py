"""An unbonded granular scene: loose spheres that collide (the seed's contact cases
at scale, and the neighbour lists' benchmark).

``granular_pack`` puts ``cells`` spheres on a cubic grid whose pitch leaves a
relative ``gap`` between neighbours, jitters their sites and radii, and gives
them random velocities: a gas of grains that collide from the first steps. No
bonds and no walls; gravity is optional. Its contacts are found by the
neighbour list (``dshaft.neighbors``), by cell list from ``CELL_LIST_MIN``
particles, so the scene scales to millions of grains.
"""

from __future__ import annotations

import numpy as np

from dshaft import checks
from dshaft.mechanics.config import MechConfig, initial_state
from dshaft.mechanics.terms import scene_params
from dshaft.scene import Scene
from dshaft.scenes.simple import _args, _count, _triple, contact_damping

__all__ = ["granular_pack"]


def granular_pack(cells=(8, 8, 8), radius: float = 0.005, gap: float = 0.2,
                  jitter: float = 0.3, polydispersity: float = 0.1,
                  velocity: float = 0.5, density: float = 2650.0,
                  contact: str = "hertz", youngs: float = 7e10, poisson: float = 0.22,
                  kn: float | None = None, restitution: float = 0.9,
                  gravity: float = 0.0, seed: int = 0) -> Scene:
    """Loose spheres on a jittered cubic grid, moving at random.

    cells: spheres per axis. radius (m): the mean radius; ``polydispersity``: the
    radii are uniform in ``radius (1 +- polydispersity)``. gap: the grid's pitch
    is ``2 radius_max (1 + gap)``; ``jitter``: each site moves by up to this
    fraction of the gap, so spheres never start overlapping. A negative gap (down
    to -0.1) makes a pre-compressed pack instead: neighbours on the grid overlap
    by up to ``-2 radius_max gap`` (less with jitter or polydispersity). velocity (m/s): each
    component normal with this sd. ``contact`` "hertz" uses ``youngs``/``poisson``
    (the damping ratio from ``restitution`` by the LIGGGHTS mapping), "linear"
    needs ``kn``. ``seed``: the random sites, radii and velocities.
    """
    checks.scalars(radius=radius, gap=gap, jitter=jitter, polydispersity=polydispersity,
                   velocity=velocity, density=density, restitution=restitution,
                   gravity=gravity)
    checks.positive("radius", radius, "m")
    checks.in_range("gap", gap, -0.1, 10.0)
    checks.in_range("jitter", jitter, 0.0, 1.0, high_open=True)
    checks.in_range("polydispersity", polydispersity, 0.0, 1.0, high_open=True)
    checks.non_negative("velocity", velocity, "m/s")
    checks.positive("density", density, "kg/m^3")
    checks.non_negative("gravity", gravity, "m/s^2")
    zeta = contact_damping(contact, restitution, kn, youngs, poisson)
    shape = tuple(_count("cells", c, 1) for c in _triple("cells", cells))
    n = int(np.prod(shape))
    rng = np.random.default_rng(int(seed))
    r_max = radius * (1.0 + polydispersity)
    pitch = 2.0 * r_max * (1.0 + gap)
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in shape], indexing="ij"), -1)
    # Each site moves at most jitter * gap * r_max per axis: sqrt(3) of that in
    # all, below the clearance 2 r_max gap between two sites, so no overlap.
    shift = rng.uniform(-1.0, 1.0, (n, 3)) * jitter * abs(gap) * r_max / np.sqrt(3.0)
    position = grid.reshape(-1, 3) * pitch + shift
    radii = radius * (1.0 + polydispersity * rng.uniform(-1.0, 1.0, n))
    mass = density * 4.0 / 3.0 * np.pi * radii**3
    vel = rng.normal(0.0, velocity, (n, 3))
    empty_i = np.zeros(0, np.int64)
    config = MechConfig(
        builder="granular_pack",
        builder_args=_args(cells=shape, radius=radius, gap=gap, jitter=jitter,
                           polydispersity=polydispersity, velocity=velocity,
                           density=density, contact=contact, youngs=youngs,
                           poisson=poisson, kn=kn, restitution=restitution,
                           gravity=gravity, seed=seed),
        reference=position,
        radius=radii,
        fixed=np.zeros(n, bool),
        bond_i=empty_i,
        bond_j=empty_i,
        bond_vector=np.zeros((0, 3)),
        contact=contact,
        dashpots=restitution < 1.0,
        gravity=gravity > 0,
    )
    params = scene_params(mass=mass, kn=0.0 if kn is None else kn, damping=zeta,
                          youngs=youngs, poisson=poisson, gravity=gravity)
    return Scene(config, params, initial_state(n, 0, vel))
