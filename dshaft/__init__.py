"""dshaft: a differentiable JAX simulator for drilled concrete shafts.

Public names: ``scenes`` (builders), ``run``, ``relax``, ``load``, ``thermal``,
``Scene``, ``Result``, and the error types.
"""

from dshaft import scenes
from dshaft.errors import InputError, SimulationError, StabilityError
from dshaft.scene import Scene
from dshaft.relaxation import Relaxed, relax
from dshaft.simulate import Result, run

__version__ = "0.1.0"


def __getattr__(name):
    # Heavier pieces load on first use.
    if name == "load":
        from dshaft.io import load

        return load
    if name == "thermal":
        import dshaft.thermal as thermal

        return thermal
    raise AttributeError(f"module 'dshaft' has no attribute {name!r}")


__all__ = [
    "scenes", "run", "relax", "load", "thermal", "Scene", "Result", "Relaxed",
    "InputError", "SimulationError", "StabilityError",
]
