"""The parameters of mechanics scenes: every term registers its ``Param``s here.

Inertia (``mass``), the bond law, each unbonded contact law of
``dshaft.contacts.LAWS``, gravity, and the foundation: per-node dashpots
(``viscous``) and springs (``ground_stiffness``) to the fixed ground, which may
differ per node and per component (``per_component`` lays them out).
``scene_params`` is what builders call: the schema's defaults with the builder's
values, plus the list of load amplitudes (``loads``: one ``{"amplitude",
"duration"}`` dict per applied load, N per node or m/s, and s). ``check_params``
(``with_params``, ``dshaft.run``, ``dshaft.relax``) refuses a shape or a value
(below a ``Param.minimum``) that the schema does not allow.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft import params as schema
from dshaft._util import concrete
from dshaft.contacts import LAWS, bonds
from dshaft.errors import InputError
from dshaft.params import Param

KIND = "mechanics"

INERTIA = (Param("mass", "kg", 0.0, "particle mass", per_particle=True),)
GRAVITY = (Param("gravity", "m/s^2", 0.0, "gravitational acceleration along -z"),)
# A shaft's Winkler springs and shaft dashpots, Lysmer's absorbing boundary (other
# normal and tangential coefficients): one value per node, or per node and component.
FOUNDATION = (
    Param("viscous", "N s/m", 0.0, "dashpot to the ground on each node, force -c v",
          per_particle=True, per_particle_vector=True, enables="viscous"),
    Param("ground_stiffness", "N/m", 0.0,
          "spring to the reference position on each node, force -k u",
          per_particle=True, per_particle_vector=True, enables="ground"),
)

schema.register(KIND, "inertia", INERTIA)
schema.register(KIND, "bonds", bonds.PARAMS)
for _law in LAWS.values():
    schema.register(KIND, _law.name, _law.params)
schema.register(KIND, "gravity", GRAVITY)
schema.register(KIND, "foundation", FOUNDATION)


def scene_params(**values) -> dict:
    """Every mechanics parameter (float64 numpy): defaults, then ``values``; and an
    empty ``loads`` list."""
    out = schema.defaults(KIND, **values)
    out["loads"] = []
    return out


def _allowed(p: Param, n_particles: int, n_bonds: int) -> dict:
    """shape -> its description, for the shapes ``p``'s schema entry allows."""
    out = {(): "a scalar"}
    if p.per_particle:
        out[(n_particles,)] = f"({n_particles},) per particle"
    if p.per_particle_vector:
        out[(n_particles, 3)] = f"({n_particles}, 3) per particle and component"
    if p.per_bond:
        out[(n_bonds,)] = f"({n_bonds},) per bond"
    return out


def shape_allowed(name: str, shape: tuple, n_particles: int, n_bonds: int) -> bool:
    """Whether a parameter of this ``shape`` is allowed by its schema entry."""
    p = schema.schema(KIND).get(name)
    return p is None or tuple(shape) in _allowed(p, n_particles, n_bonds)


def check_shapes(params: dict, n_particles: int, n_bonds: int) -> None:
    """InputError naming the first parameter whose array shape its schema entry
    does not allow, with the shapes it does allow."""
    for name, p in schema.schema(KIND).items():
        if name not in params:
            continue
        allowed = _allowed(p, n_particles, n_bonds)
        shape = tuple(np.shape(params[name]))
        if shape not in allowed:
            raise InputError(f"params[{name!r}] has shape {shape}; {name} ({p.doc}, "
                             f"{p.unit}) must be {' or '.join(allowed.values())}")


def check_params(params: dict, n_particles: int, n_bonds: int) -> None:
    """``check_shapes``, then InputError naming the first parameter below its
    schema entry's ``minimum`` (its value and the limit). Values under ``jit``
    (tracers without a value) are not checked."""
    check_shapes(params, n_particles, n_bonds)
    for name, p in schema.schema(KIND).items():
        if p.minimum is None or name not in params:
            continue
        value = concrete(params[name])
        if value is not None:
            checks.at_least(name, value, p.minimum, "" if p.unit == "1" else p.unit)


def per_component(value, dtype):
    """A per-node parameter of shape (), (N,) or (N, 3) as an array that broadcasts
    against (N, 3) particle arrays: (), (N, 1) or (N, 3)."""
    x = jnp.asarray(value, dtype)
    return x[:, None] if x.ndim == 1 else x
