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


def shape_allowed(name: str, shape: tuple, n_particles: int, n_bonds: int) -> bool:
    """Whether a parameter of this ``shape`` is allowed by its schema entry."""
    p = schema.schema(KIND).get(name)
    if p is None or shape == ():
        return True
    return ((p.per_particle and shape == (n_particles,))
            or (p.per_bond and shape == (n_bonds,)))


def check_shapes(params: dict, n_particles: int, n_bonds: int) -> None:
    """InputError naming the first parameter whose array shape its schema entry
    does not allow, with the shapes it does allow."""
    table = schema.schema(KIND)
    for name, p in table.items():
        if name not in params:
            continue
        shape = tuple(np.shape(params[name]))
        if not shape_allowed(name, shape, n_particles, n_bonds):
            allowed = ["a scalar"]
            if p.per_particle:
                allowed.append(f"({n_particles},) per particle")
            if p.per_bond:
                allowed.append(f"({n_bonds},) per bond")
            raise InputError(f"params[{name!r}] has shape {shape}; {name} ({p.doc}, "
                             f"{p.unit}) must be {' or '.join(allowed)}")
