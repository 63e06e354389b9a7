"""dshaft: a differentiable JAX simulator for drilled concrete shafts.

Public names: ``scenes`` (builders), ``run``, ``relax``, ``load``, ``thermal``,
``Scene``, ``Result``, and the error types.
"""

import warnings

# jax-md's neighbour-list pruning scatters int64 into int32 under x64; harmless.
warnings.filterwarnings(
    "ignore", message="scatter inputs have incompatible types", category=FutureWarning
)

from dshaft import scenes  # noqa: E402
from dshaft.errors import InputError, SimulationError, StabilityError  # noqa: E402
from dshaft.relaxation import Relaxed, relax  # noqa: E402
from dshaft.scene import Scene  # noqa: E402
from dshaft.simulate import Result, run  # noqa: E402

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
