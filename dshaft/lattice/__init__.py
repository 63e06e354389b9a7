"""The one FCC lattice every scene lives on (``fcc``) and its four simple-cubic
sub-lattices (``sublattice``), which the mechanics stencil and the thermal network
both use."""

from dshaft.lattice.fcc import (
    HALF_VECTORS,
    NEIGHBOUR_VECTORS,
    ROTATIONS,
    SQRT2,
    Lattice,
    chain,
    fcc_box,
)

__all__ = ["HALF_VECTORS", "NEIGHBOUR_VECTORS", "ROTATIONS", "SQRT2", "Lattice",
           "chain", "fcc_box"]
