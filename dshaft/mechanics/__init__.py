"""Bonded-sphere DEM mechanics: config and state, loads, the one integrator, force
backends, energy, time step, dynamic relaxation, average stress, and the simulator
factory that picks a scene's kernel and loop (``make_simulator``)."""

from dshaft.mechanics import stress, terms
from dshaft.mechanics.config import Load, MechConfig, MechState, position
from dshaft.mechanics.relaxation import Relaxed, relax
from dshaft.mechanics.simulator import (
    Backend,
    PerformanceWarning,
    Simulator,
    make_simulator,
)

__all__ = ["Backend", "Load", "MechConfig", "MechState", "PerformanceWarning",
           "Relaxed", "Simulator", "make_simulator", "position", "relax", "stress",
           "terms"]
