"""``curing_shaft``: a drilled shaft curing in soil, with the stresses and cracks its
heat causes (``dshaft.coupling.curing``; issue 13).

The thermal half is ``dshaft.scenes.drilled_shaft`` (its arguments mean the same);
the mechanics run on the same lattice's nodes, the shaft's and the soil's within
``extent`` of the shaft's surface and ``depth_below_toe`` below its toe. The law
parameters (``dshaft.coupling.laws.DEFAULTS``) are scene params, so
``scene.with_params(creep_coefficient=0.0)`` and ``jax.grad`` see them.
"""

from __future__ import annotations

import numpy as np

from dshaft import checks
from dshaft.coupling import laws
from dshaft.coupling.curing import CuringConfig, lattice
from dshaft.errors import InputError
from dshaft.scene import Scene
from dshaft.scenes.thermal import drilled_shaft
from dshaft.thermal.hydration import Mix, Soil

__all__ = ["curing_shaft"]


def curing_shaft(length: float = 10.0, diameter: float = 1.2, spacing: float = 0.1,
                 mix=None, soil=None, air_temperature=25.0, h_conv: float = 10.0,
                 placement_temperature: float = 25.0, symmetry: str = "quarter",
                 extent: float | None = None, depth_below_toe: float | None = None,
                 poisson: float = 0.2, soil_poisson: float = 0.3,
                 cover: float = 0.075, **law) -> Scene:
    """A curing drilled shaft in soil with its mechanics (see the module docstring).

    length, diameter, spacing: m. mix (``dshaft.thermal.Mix``), soil
    (``dshaft.thermal.Soil`` or layers), air_temperature (degC or a series),
    h_conv, placement_temperature (degC), symmetry ("quarter" or "full"): as for
    ``drilled_shaft``. extent, depth_below_toe: the soil lattice that restrains the
    shaft, m beyond its surface and below its toe (default half the diameter each,
    within the thermal soil); its outer faces are held. poisson, soil_poisson: the
    lattice's Poisson ratios for stress along the axis. cover: the cage's cover, m
    (where the "cage" region is). law: any of ``dshaft.coupling.laws.DEFAULTS``
    (modulus Pa, modulus_exponent, tensile_strength Pa, strength_exponent,
    set_degree alpha_0, expansion 1/K, creep_coefficient, autogenous_shrinkage,
    soil_modulus Pa, soil_expansion 1/K, interface_strength Pa).
    """
    checks.unknown_keys("curing_shaft", law, list(laws.DEFAULTS))
    values = {**laws.DEFAULTS, **{k: float(v) for k, v in law.items()}}
    laws.check(values)
    for name, value in (("poisson", poisson), ("soil_poisson", soil_poisson)):
        checks.in_range(name, value, 0.05, 0.45)
    mix = Mix() if mix is None else mix
    thermal = drilled_shaft(length=length, diameter=diameter, spacing=spacing, mix=mix,
                            soil=soil, air_temperature=air_temperature, h_conv=h_conv,
                            placement_temperature=placement_temperature,
                            symmetry=symmetry)
    tc = thermal.config
    radius = 0.5 * diameter
    u = tc.grid.unit
    room = tc.dim("half_width") - radius - u
    below_room = -tc.dim("bottom") - length - u
    extent = min(0.5 * diameter, room) if extent is None else float(extent)
    depth_below_toe = (min(0.5 * diameter, below_room) if depth_below_toe is None
                       else float(depth_below_toe))
    checks.positive("extent", extent, "m")
    checks.positive("depth_below_toe", depth_below_toe, "m")
    if extent > room + 1e-9 or depth_below_toe > below_room + 1e-9:
        raise InputError(f"extent={extent!r} m / depth_below_toe={depth_below_toe!r} m "
                         f"reach beyond the thermal soil (at most {room:.3g} m and "
                         f"{below_room:.3g} m): give a larger Soil.extent or "
                         "Soil.depth_below_toe, or a smaller extent")
    checks.in_range("cover", cover, 0.0, radius, low_open=True, high_open=True)
    full = symmetry == "full"
    half = radius + extent
    bottom = -length - depth_below_toe

    def box(idx, pos):
        inside = ((np.abs(pos[:, 0]) <= half + 1e-9) & (np.abs(pos[:, 1]) <= half + 1e-9)
                  & (pos[:, 2] >= bottom - 1e-9))
        face = ((np.abs(pos[:, 0]) > half - u + 1e-9)
                | (np.abs(pos[:, 1]) > half - u + 1e-9) | (pos[:, 2] < bottom + u - 1e-9))
        return np.where(inside, np.where(face, 1, 0), -1)

    fields = lattice(tc.grid, tc.concrete, box, full, poisson, soil_poisson)
    groups, section = _regions(fields["position"], fields["concrete"], radius, length,
                               cover, u)
    dims = (("radius", radius), ("length", float(length)), ("extent", extent),
            ("depth_below_toe", depth_below_toe), ("cover", float(cover)),
            ("symmetry", symmetry), ("spacing", float(spacing)))
    args = tuple((k, repr(v)) for k, v in dict(
        length=length, diameter=diameter, spacing=spacing, mix=mix, soil=soil,
        air_temperature=air_temperature, h_conv=h_conv,
        placement_temperature=placement_temperature, symmetry=symmetry,
        extent=extent, depth_below_toe=depth_below_toe, poisson=poisson,
        soil_poisson=soil_poisson, cover=cover, **law).items())
    config = CuringConfig(builder="curing_shaft", builder_args=args, thermal=tc,
                          area=laws.bond_area(spacing), groups=groups, section=section,
                          dims=dims, mix=mix,
                          temperatures=(float(placement_temperature),
                                        _soil_temperature(soil)), **fields)
    return Scene(config, {**thermal.params, **values}, thermal.state)


def _soil_temperature(soil) -> float:
    first = soil if soil is None or isinstance(soil, (Soil, dict)) else list(soil)[0]
    if first is None:
        return Soil().temperature
    return float(first["temperature"] if isinstance(first, dict) and
                 "temperature" in first else getattr(first, "temperature",
                                                     Soil().temperature))


def _regions(position, concrete, radius, length, cover, u):
    """The centre, cage and surface node groups over the middle third of the
    length, and the vertical section y = 0."""
    r = np.hypot(position[:, 0], position[:, 1])
    z = position[:, 2]
    middle = concrete & (z < -length / 3.0) & (z > -2.0 * length / 3.0)
    r_out = np.max(r[concrete])
    centre = middle & (r <= max(0.15 * radius, 1.01 * u))
    cage = middle & (np.abs(r - (radius - cover)) <= 0.75 * u)
    if not cage.any():
        cage = middle & (np.abs(r - (radius - cover)) <= np.min(
            np.abs(r[middle] - (radius - cover))) + 1e-9)
    surface = middle & (r >= r_out - 1.01 * u)
    groups = tuple(np.flatnonzero(g).astype(np.int64) for g in (centre, cage, surface))
    section = np.flatnonzero(np.abs(position[:, 1]) < 0.5 * u).astype(np.int64)
    return groups, section
