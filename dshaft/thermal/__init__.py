"""Thermal curing of drilled shafts (seed chapter 5.3; PHYSICS.md section 3).

Hydration heat (Schindler & Folliard 2005) on the FCC thermal-resistance network of
shaft and soil, integrated with diffrax. Public names: ``Mix``, ``Soil``,
``cage_probes``, ``run_thermal``, ``from_table``, ``daily_cycle``; the scene builders
are ``dshaft.scenes.drilled_shaft``, ``thermal_slab`` and ``thermal_cylinder``.
"""

from dshaft.thermal.hydration import Mix, Soil, from_table
from dshaft.thermal.run import cage_probes, run_thermal
from dshaft.thermal.air import daily_cycle

__all__ = ["Mix", "Soil", "cage_probes", "daily_cycle", "from_table", "run_thermal"]
