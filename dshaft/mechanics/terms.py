"""The parameters of mechanics scenes: every term registers its ``Param``s here.

Inertia (``mass``), the bond law, each unbonded contact law of
``dshaft.contacts.LAWS`` and gravity. ``scene_params`` is what builders call: the
schema's defaults with the builder's values, plus the list of load amplitudes
(``loads``: one ``{"amplitude", "duration"}`` dict per applied load, N per node or
m/s, and s).
"""

from __future__ import annotations

import numpy as np

from dshaft import params as schema
from dshaft.contacts import LAWS, bonds
from dshaft.errors import InputError
from dshaft.params import Param

KIND = "mechanics"

INERTIA = (Param("mass", "kg", 0.0, "particle mass", per_particle=True),)
GRAVITY = (Param("gravity", "m/s^2", 0.0, "gravitational acceleration along -z"),)

schema.register(KIND, "inertia", INERTIA)
schema.register(KIND, "bonds", bonds.PARAMS)
for _law in LAWS.values():
    schema.register(KIND, _law.name, _law.params)
schema.register(KIND, "gravity", GRAVITY)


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
