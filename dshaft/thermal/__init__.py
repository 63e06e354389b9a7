"""Thermal curing of drilled shafts (seed chapter 5.3; PHYSICS.md section 3).

Hydration heat (Schindler & Folliard 2005) on the FCC thermal-resistance network of
shaft and soil, integrated with diffrax. Public names: ``Mix``, ``Soil``,
``cage_probes``, ``run_thermal``, ``from_table``, ``daily_cycle``; the scene builders
are ``dshaft.scenes.drilled_shaft``, ``thermal_slab`` and ``thermal_cylinder``.

Modules, from the leaves up: ``hydration`` (the mix and its laws), ``geometry`` (the
dense FCC grid), ``air`` (air temperature), ``config`` (config, state, device
arrays), ``conduction`` (the bond conductances and the one-pass flow),
``materials`` (k and rho c per site; the parameter schema), ``step`` (the explicit
step, its stability limit, and the ``Simulator`` that ``dshaft.make_simulator``
returns for a thermal scene, registered at import) and ``run`` (``run_thermal``).
"""

from dshaft.thermal import step  # noqa: F401  (registers the thermal simulator)
from dshaft.thermal.air import daily_cycle
from dshaft.thermal.hydration import Mix, Soil, from_table
from dshaft.thermal.run import cage_probes, run_thermal

__all__ = ["Mix", "Soil", "cage_probes", "daily_cycle", "from_table", "run_thermal"]
