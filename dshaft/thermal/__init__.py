"""Thermal curing of drilled shafts (seed chapter 5.3; PHYSICS.md section 3).

Hydration heat (Schindler & Folliard 2005) on the FCC thermal-resistance network of
shaft and soil, integrated with diffrax. Public names: ``Mix``, ``Soil``,
``SoilLayer``, ``cage_probes``, ``sample`` (a field interpolated at points,
differentiable in them), ``run_thermal``, ``from_table``, ``daily_cycle``; the scene
builders are ``dshaft.scenes.drilled_shaft``, ``thermal_slab`` and
``thermal_cylinder``.

Modules, from the leaves up: ``hydration`` (the mix and its laws), ``geometry`` (the
dense FCC grid), ``fraction`` (a radius profile's sub-cell concrete fraction),
``probes`` (a field interpolated at points), ``air`` (air temperature), ``config``
(config, state, device arrays), ``conduction`` (the bond conductances and the
one-pass flow), ``materials`` (k and rho c per site; soil layers; the parameter
schema), ``step`` (the explicit
step, its stability limit, and the ``Simulator`` that ``dshaft.make_simulator``
returns for a thermal scene, registered at import) and ``run`` (``run_thermal``).
"""

from dshaft.thermal import step  # noqa: F401  (registers the thermal simulator)
from dshaft.thermal.air import daily_cycle
from dshaft.thermal.hydration import Mix, Soil, from_table
from dshaft.thermal.materials import SoilLayer
from dshaft.thermal.probes import sample
from dshaft.thermal.run import cage_probes, run_thermal

__all__ = ["Mix", "Soil", "SoilLayer", "cage_probes", "daily_cycle", "from_table",
           "run_thermal", "sample"]
