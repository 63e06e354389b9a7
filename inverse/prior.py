"""What the engineer tells the inversion about the shaft: ``ShaftPrior``."""

from __future__ import annotations

import dataclasses

from dshaft import checks
from dshaft.errors import InputError
from dshaft.scenes import piles

# Concrete's bar speed is rarely known better than this (PHYSICS.md 4).
SPEED_SPREAD = 0.125
# Without a length_range the as-built length is taken as known within this.
LENGTH_SPREAD = 0.10


def _range(name, value, default, unit):
    if value is None:
        return default
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} must be a pair (low, high) in {unit}") from None
    if not 0.0 < lo < hi:
        raise InputError(f"{name}=({lo}, {hi}) must satisfy 0 < low < high ({unit})")
    return lo, hi


@dataclasses.dataclass(frozen=True)
class ShaftPrior:
    """The shaft as built, and how well each number is known.

    length: the as-built length, m (head to toe). diameter: nominal, m.
    wave_speed: the concrete's nominal bar speed, m/s; wave_speed_range (low, high)
      the range it is known within (default +-12.5 %).
    length_range: (low, high) m, the range the length is sought in (default
      +-10 % of ``length``).
    soil: the nominal ``dshaft.SoilLayer`` list (default one layer of Vs = 200 m/s
      over the shaft); the inversion scales its stiffness and damping.
    toe: the expected support, "soil", "rock" or "free" (the inversion fits the toe's
      impedance; this sets where it starts).
    density: the concrete's density, kg/m^3.
    """

    length: float
    diameter: float
    wave_speed: float = 4000.0
    wave_speed_range: tuple | None = None
    length_range: tuple | None = None
    soil: tuple | None = None
    toe: str = "soil"
    density: float = 2400.0

    def __post_init__(self):
        checks.scalars(length=self.length, diameter=self.diameter,
                       wave_speed=self.wave_speed, density=self.density)
        checks.positive("ShaftPrior.length", self.length, "m")
        checks.positive("ShaftPrior.diameter", self.diameter, "m")
        checks.positive("ShaftPrior.wave_speed", self.wave_speed, "m/s")
        checks.positive("ShaftPrior.density", self.density, "kg/m^3")
        checks.choice("ShaftPrior.toe", self.toe, piles.TOES)
        c = float(self.wave_speed)
        speed = _range("ShaftPrior.wave_speed_range", self.wave_speed_range,
                       (c * (1 - SPEED_SPREAD), c * (1 + SPEED_SPREAD)), "m/s")
        if not speed[0] <= c <= speed[1]:
            raise InputError(f"ShaftPrior.wave_speed={c} lies outside its "
                             f"wave_speed_range {speed}")
        length = float(self.length)
        lengths = _range("ShaftPrior.length_range", self.length_range,
                         (length * (1 - LENGTH_SPREAD), length * (1 + LENGTH_SPREAD)),
                         "m")
        if not lengths[0] <= length <= lengths[1]:
            raise InputError(f"ShaftPrior.length={length} lies outside its "
                             f"length_range {lengths}")
        soil = self.soil
        if soil is None:
            soil = [piles.SoilLayer(0.0, lengths[1], 200.0, 1900.0, 0.3)]
        layers = piles.soil_layers(soil, lengths[1])
        if not layers:
            raise InputError("ShaftPrior.soil is empty: give at least one "
                             "dshaft.SoilLayer (the inversion scales its stiffness)")
        object.__setattr__(self, "wave_speed_range", speed)
        object.__setattr__(self, "length_range", lengths)
        object.__setattr__(self, "soil", layers)
