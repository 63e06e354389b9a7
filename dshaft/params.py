"""The parameter schema: every differentiable number a scene carries, declared once.

Each contact law and physics term declares its parameters as ``Param`` records
(name, SI unit, default, doc, whether per-particle or per-bond arrays are allowed,
and which static flag of the config setting it switches on). Builders fill a scene's
``params`` from the schema (``defaults``), ``dshaft.io`` writes the units into HDF5
(``unit``), calibration builds its parameter dicts from it and ``with_params``
suggests names from it. A new law is one module that declares its ``Param``s plus
its registration (``dshaft.contacts``); nothing else keeps a list of names.

A leaf module: ``register`` is called by the modules that declare parameters
(``dshaft.mechanics.terms``, ``dshaft.contacts``, ``dshaft.thermal``) at import.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of a law or physics term.

    name: key in ``scene.params``. unit: SI unit ("1" for dimensionless).
    default: value when the builder is not given one. doc: one line.
    per_particle / per_bond: whether an (N,) or (B,) array is allowed besides a
    scalar. per_particle_vector: whether an (N, 3) array (one value per particle
    and component, e.g. a dashpot with other normal and tangential coefficients)
    is allowed too. enables: name of a boolean config flag that setting this
    parameter switches on (``damping`` -> ``dashpots``), or "". minimum: the
    smallest value allowed (a thermal expansion coefficient must be >= 0), or
    None for no limit; ``with_params`` and the runs refuse a value below it.
    """

    name: str
    unit: str
    default: float
    doc: str
    per_particle: bool = False
    per_bond: bool = False
    enables: str = ""
    per_particle_vector: bool = False
    minimum: float | None = None


# kind ("mechanics", "thermal") -> term name -> its parameters.
_TERMS: dict[str, dict[str, tuple[Param, ...]]] = {}


def register(kind: str, term: str, params) -> None:
    """Declare the parameters of one term (a contact law, gravity, ...) of ``kind``
    scenes. A name declared by two terms must agree on its unit."""
    table = _TERMS.setdefault(kind, {})
    for p in params:
        for other_term, others in table.items():
            for q in others:
                if q.name == p.name and q.unit != p.unit and other_term != term:
                    raise ValueError(
                        f"parameter {p.name!r} of {term!r} has unit {p.unit!r} but "
                        f"{other_term!r} declares {q.unit!r}")
    table[term] = tuple(params)


def schema(kind: str) -> dict[str, Param]:
    """All parameters of ``kind`` scenes, by name, in declaration order (a name
    shared by several terms appears once; arrays allowed if any term allows them)."""
    out: dict[str, Param] = {}
    for params in _TERMS.get(kind, {}).values():
        for p in params:
            if p.name in out:
                q = out[p.name]
                p = dataclasses.replace(
                    q, per_particle=q.per_particle or p.per_particle,
                    per_bond=q.per_bond or p.per_bond, enables=q.enables or p.enables,
                    per_particle_vector=q.per_particle_vector or p.per_particle_vector,
                    minimum=q.minimum if p.minimum is None else (
                        p.minimum if q.minimum is None else max(p.minimum, q.minimum)))
            out[p.name] = p
    return out


def terms(kind: str) -> dict[str, tuple[Param, ...]]:
    """term name -> its parameters, for ``kind`` scenes."""
    return dict(_TERMS.get(kind, {}))


def defaults(kind: str, **values) -> dict:
    """A params dict of every ``kind`` parameter: the schema's defaults, replaced by
    ``values`` (float64 numpy arrays). Unknown names raise ``KeyError``."""
    table = schema(kind)
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise KeyError(f"no {kind} parameter named {unknown[0]!r}")
    return {name: np.asarray(values.get(name, p.default), float)
            for name, p in table.items()}


def unit(name: str) -> str:
    """The SI unit of a parameter of any kind of scene ("" if none declares it)."""
    for table in _TERMS.values():
        for params in table.values():
            for p in params:
                if p.name == name:
                    return p.unit
    return ""
