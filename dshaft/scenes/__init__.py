"""Scene builders: each returns a ``Scene`` ready for ``dshaft.run`` / ``dshaft.relax``.

Mechanics (``simple``): ``ball_stack``, ``ball_chain``, ``fcc_block``,
``binary_collision``, and ``with_load``; unbonded grains (``granular``):
``granular_pack``. Thermal (``thermal``): ``drilled_shaft``,
``thermal_slab``, ``thermal_cylinder``. Piles: ``shaft_wave`` (a shaft in layered soil
on one FCC lattice) and ``pile_1d`` (the same test on a 1-D rod); their records in
``piles``; ``load_test`` (their static axial load test). ``BUILDERS`` lists the
builders a TOML scene file may name.
"""

from dshaft.scenes import simple, thermal
from dshaft.scenes.curing import curing_shaft
from dshaft.scenes.granular import granular_pack
from dshaft.scenes.load_test import LoadTest, load_test
from dshaft.scenes.pile_1d import pile_1d
from dshaft.scenes.shaft_wave import shaft_wave
from dshaft.scenes.simple import (
    ball_chain,
    ball_stack,
    binary_collision,
    fcc_block,
    with_load,
)
from dshaft.scenes.thermal import drilled_shaft, thermal_cylinder, thermal_slab

BUILDERS = simple.BUILDERS + ("granular_pack",) + tuple(thermal.__all__) + (
    "pile_1d", "shaft_wave", "curing_shaft")

__all__ = ["BUILDERS", "ball_chain", "ball_stack", "binary_collision", "curing_shaft",
           "drilled_shaft",
           "fcc_block", "granular_pack", "LoadTest", "load_test", "pile_1d", "shaft_wave", "thermal_cylinder", "thermal_slab", "with_load"]
