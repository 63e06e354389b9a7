"""``dshaft.run``: any scene forward in time, dispatched on its config's type.

Mechanics scenes (``MechConfig``) go to ``dshaft.mechanics.driver.run_mechanics``,
thermal scenes (``ThermalConfig``) to ``dshaft.thermal.run.run_thermal``, curing-
stress scenes (``CuringConfig``) to ``dshaft.coupling.run.run_curing``.
"""

from __future__ import annotations

from dshaft.coupling.curing import CuringConfig
from dshaft.coupling.run import run_curing
from dshaft.errors import InputError
from dshaft.mechanics import sharding
from dshaft.mechanics.config import MechConfig
from dshaft.mechanics.driver import run_mechanics
from dshaft.result import Result
from dshaft.scene import Scene
from dshaft.thermal.config import ThermalConfig
from dshaft.thermal.run import run_thermal

DRIVERS = {MechConfig: run_mechanics, ThermalConfig: run_thermal,
           CuringConfig: run_curing}


def run(scene: Scene, duration=None, n_steps=None, dt=None, **kwargs) -> Result:
    """Run a scene forward; see ``Result`` for what comes back.

    Give ``duration`` (s) or ``n_steps``; ``dt`` (s), or None for a safe fraction of
    the critical step (``safety``, default 0.1 for mechanics).

    Mechanics: ``receivers`` {quantity: node indices} with quantity in position /
    displacement / velocity / acceleration / force (displacement from the
    reference lattice keeps full precision in float32, absolute position does
    not); ``sample_every`` in steps, or None (the default) for at most 100
    evenly spaced samples; ``energy`` True (every term, the default), False, or a
    list of terms (kinetic, rotational, elastic, gravitational, dissipated,
    external, total): terms not asked for are not computed; ``kernel`` "auto",
    "generic" or "stencil" (see ``dshaft.make_simulator``).
    Thermal scenes take ``probes`` and ``sample_every`` in seconds (see
    ``dshaft.thermal``).
    Both: ``dtype`` "float32"/"float64" (default: float64 when jax_enable_x64 is on,
    else float32); ``output``: an HDF5 path written at the end, and also when the
    run is interrupted or fails, with what was recorded so far; ``progress``: a
    progress bar; ``snapshots``: write the particle fields for ParaView every that
    many steps (mechanics) or seconds (thermal), and at the start and the end, to
    ``snapshot_path`` (a .pvd for VTK XML, a .xmf for XDMF + HDF5) or, without it,
    to ``<output stem>_snapshots.pvd`` beside ``output`` (see ``dshaft.snapshots``;
    an interrupted or failed run keeps the snapshots written so far).
    ``devices``: mechanics lattices (bonded, no unbonded contacts) only: run on that
    many devices (an int, or "all"), the arrays split along z
    (``dshaft.mechanics.sharding``); the default 1 runs on one device as always.
    """
    driver = DRIVERS.get(type(scene.config))
    if driver is None:
        raise InputError(f"dshaft.run has no driver for a {type(scene.config).__name__} "
                         "scene")
    if driver is not run_mechanics and "devices" in kwargs:
        if sharding.device_count(kwargs.pop("devices")) != 1:
            raise InputError(f"devices > 1: {type(scene.config).__name__} scenes do not "
                             "run sharded yet (bonded mechanics lattices do); use "
                             "devices=1")
    return driver(scene, duration=duration, n_steps=n_steps, dt=dt, **kwargs)
