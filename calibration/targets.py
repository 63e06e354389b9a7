"""Continuum wave-speed targets of an isotropic elastic material (SI units).

For Young's modulus ``E`` (Pa), Poisson ratio ``nu`` and density ``rho`` (kg/m^3):

- P-wave (dilatational) speed ``c_p = sqrt(E (1 - nu) / (rho (1 + nu) (1 - 2 nu)))``;
- S-wave (shear) speed ``c_s = sqrt(E / (2 rho (1 + nu)))``;
- bar (rod) speed ``c_bar = sqrt(E / rho)``, for wavelengths much longer than the
  diameter (the speed a sonic-echo test sees, ASTM D5882).

Reference: PHYSICS.md section 2 ("continuum targets"); Graff, *Wave Motion in
Elastic Solids* (1975), ch. 2 and 5.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from dshaft import checks


class Targets(NamedTuple):
    """Wave-speed targets, m/s, and the material they come from."""

    cp: float
    cs: float
    bar: float
    youngs: float
    poisson: float
    density: float

    def to_dict(self) -> dict:
        return dict(self._asdict())


def check_material(youngs, poisson, density) -> None:
    """Raise ``InputError`` for a non-positive modulus/density or nu outside (-1, 0.5)."""
    checks.positive("youngs", youngs, "Pa")
    checks.in_range("poisson", poisson, -1.0, 0.5, low_open=True, high_open=True)
    checks.positive("density", density, "kg/m^3")


def targets_from_material(youngs: float, poisson: float, density: float) -> Targets:
    """P, S and bar wave speeds (m/s) of an isotropic material; see the module doc."""
    check_material(youngs, poisson, density)
    e, nu, rho = float(youngs), float(poisson), float(density)
    cp = math.sqrt(e * (1.0 - nu) / (rho * (1.0 + nu) * (1.0 - 2.0 * nu)))
    cs = math.sqrt(e / (2.0 * rho * (1.0 + nu)))
    return Targets(cp=cp, cs=cs, bar=math.sqrt(e / rho), youngs=e, poisson=nu,
                   density=rho)
