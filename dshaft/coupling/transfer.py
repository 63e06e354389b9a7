"""Curing cracks into another scene of the same shaft: ``with_cracks``.

A curing run's concrete cracks (its crack list, ``Result.fields["cracks"]``: each
broken bond's midpoint) are broken bonds of a mechanics scene built on a "100"
lattice of the same spacing with the head at z = 0 and the axis at x = y = 0, such
as ``dshaft.scenes.shaft_wave`` (a sonic-echo record of the cracked shaft) and so
``dshaft.scenes.load_test``. Every bond of the target whose midpoint is a crack's
is set broken (``MechState.bond_intact``); a quarter model's cracks are mirrored
into the four quadrants. The two lattices may differ in parity along z (the
thermal grid's layers are counted from its bottom): the cracks are then moved by
one layer spacing ``d / sqrt 2`` along z, whichever of 0 and +-1 layer matches most.
"""

from __future__ import annotations

import numpy as np

from dshaft.coupling.curing import CONCRETE
from dshaft.errors import InputError
from dshaft.lattice import SQRT2
from dshaft.mechanics.config import MechConfig


def _keys(points, unit) -> np.ndarray:
    return np.round(np.asarray(points) / (0.5 * unit)).astype(np.int64)


def with_cracks(scene, result, spacing: float | None = None):
    """(scene with the cracks' bonds broken, info {"cracks", "matched", "bonds",
    "shift_m"}) for a bonded mechanics ``scene`` and a curing ``result`` (a run's or
    ``dshaft.load``'s)."""
    config = scene.config
    if not isinstance(config, MechConfig) or not config.n_bonds:
        raise InputError("with_cracks needs a bonded mechanics scene (e.g. shaft_wave)")
    cracks = result.fields["cracks"]
    get = (lambda k: cracks[k][0]) if isinstance(cracks["kind"], tuple) else (
        lambda k: cracks[k])
    kind = np.asarray(get("kind"))
    points = np.asarray(get("position")).reshape(-1, 3)[kind == CONCRETE]
    d = config.lattice_spacing if spacing is None else spacing
    curing_d = _curing_spacing(result)
    if curing_d is not None and abs(curing_d - d) > 1e-9 * d:
        raise InputError(f"the curing run's spacing {curing_d} m differs from the "
                         f"scene's {d} m: build the scene at the same spacing")
    if _quarter(result):
        points = np.concatenate([points * s for s in
                                 ([1, 1, 1], [-1, 1, 1], [1, -1, 1], [-1, -1, 1])])
    unit = d / SQRT2
    mid = 0.5 * (config.reference[config.bond_i] + config.reference[config.bond_j])
    table = {tuple(k): b for b, k in enumerate(_keys(mid, unit))}
    best = (-1, 0.0, np.zeros(0, np.int64))
    for shift in (0.0, unit, -unit):
        keys = {tuple(k) for k in _keys(points + [0.0, 0.0, shift], unit)}
        hit = np.array(sorted(table[k] for k in keys if k in table), np.int64)
        if hit.size > best[0]:
            best = (hit.size, shift, hit)
    _, shift, hit = best
    if points.size and not hit.size:
        raise InputError("no crack of the curing run lies on a bond of this scene: "
                         "the lattices do not line up (same spacing, head at z = 0, "
                         "axis at x = y = 0 are needed)")
    intact = np.asarray(scene.state.bond_intact, bool).copy()
    intact[hit] = False
    info = {"cracks": int(len(points)), "matched": int(hit.size),
            "bonds": int(config.n_bonds), "shift_m": float(shift)}
    return scene.with_state(scene.state._replace(bond_intact=intact)), info


def _quarter(result) -> bool:
    scene = getattr(result, "scene", None)
    if scene is not None:
        return dict(scene.config.dims).get("symmetry") == "quarter"
    return "'quarter'" in str(getattr(result, "builder_args", {}).get("symmetry", ""))


def _curing_spacing(result) -> float | None:
    scene = getattr(result, "scene", None)
    if scene is not None:
        return float(dict(scene.config.dims)["spacing"])
    args = getattr(result, "builder_args", {})
    return float(args["spacing"]) if "spacing" in args else None
