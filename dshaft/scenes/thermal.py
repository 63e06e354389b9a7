"""Thermal scene builders: ``drilled_shaft``, ``thermal_slab``, ``thermal_cylinder``.

Coordinates in metres, temperatures in degC, time in s. ``drilled_shaft`` has its
axis on x = y = 0, head at z = 0 (the ground surface) and toe at z = -length;
``thermal_cylinder`` its axis on x = y = 0 from z = 0 to z = length; ``thermal_slab``
its faces at z = 0 and z = thickness, periodic sideways. Shaft and cylinder are
modelled as a quarter (insulated symmetry planes x = 0 and y = 0, see
``geometry``); energies and the summary refer to the whole body. The parameters a
scene carries are those of the thermal terms it uses, with their units, as
declared in ``dshaft.thermal.materials.TERMS`` (``dshaft.params`` kind "thermal").
"""

from __future__ import annotations

import numpy as np

from dshaft import checks
from dshaft.errors import InputError
from dshaft.lattice import SQRT2
from dshaft.params import unit
from dshaft.scene import Scene
from dshaft.thermal.air import air_series
from dshaft.thermal.config import ThermalConfig, initial_state
from dshaft.thermal.geometry import build_grid
from dshaft.thermal.hydration import Mix, Soil
from dshaft.thermal.materials import scene_params

__all__ = ["drilled_shaft", "thermal_cylinder", "thermal_slab"]


def _args(**kwargs):
    return tuple((k, repr(v)) for k, v in kwargs.items())


def _params(k_u, rho_c, heat_rate, h_conv, air, mix: Mix | None = None,
            soil: Soil | None = None, radius=None) -> dict:
    """The scene's params: the names of the thermal terms it uses
    (``dshaft.thermal.materials.TERMS``), valued from the builder's arguments."""
    terms = ["conduction", "generation", "convection"]
    values = {"k_u": float(k_u), "rho_c": float(rho_c), "heat_rate": float(heat_rate),
              "h_conv": float(h_conv), "air_temperature": air}
    if mix is not None:
        terms += ["hydration", "van_breugel"]
        values.update(mix.parameters())
        masses = mix.masses()
        values.update(binder=mix.binder, water_mass=masses["water"],
                      aggregate_mass=masses["aggregate"], c_cement=mix.c_cement,
                      c_aggregate=mix.c_aggregate, c_water=mix.c_water)
    if soil is not None:
        terms.append("soil")
        values.update(soil_k=soil.conductivity, soil_rho_c=soil.heat_capacity)
    if radius is not None:
        terms.append("shaft")
        values["radius"] = radius
    return scene_params(terms, **values)


def _pairs(grid, concrete):
    """(centre, surface) flat indices per layer: the concrete nodes nearest to and
    farthest from the axis near the plane y = 0."""
    pos = grid.positions()
    r = np.hypot(pos[..., 0], pos[..., 1])
    sel = grid.node & concrete & (np.indices(grid.shape)[1] <= 1)
    nx, ny, nz = grid.shape
    flat_sel = sel.reshape(nx * ny, nz)
    flat_r = r.reshape(nx * ny, nz)
    inner = np.argmin(np.where(flat_sel, flat_r, np.inf), axis=0)
    outer = np.argmax(np.where(flat_sel, flat_r, -np.inf), axis=0)
    layers = np.flatnonzero(flat_sel.sum(0) >= 2)
    centre = inner[layers] * nz + layers
    surface = outer[layers] * nz + layers
    return centre.astype(np.int64), surface.astype(np.int64)


def _config(builder, args, grid, concrete, dims, mix=None, soil=False, profile=None,
            air_times=None, symmetry=4.0, pairs=False, ref=21.0):
    nominal = concrete > 0.5
    centre, surface = (_pairs(grid, nominal) if pairs
                       else (np.zeros(0, np.int64), np.zeros(0, np.int64)))
    empty = np.zeros((0,))
    prof = profile or {"node_radius": empty, "layer": np.zeros(0, np.int64),
                       "shaft_layer": empty, "width": 0.0}
    return ThermalConfig(
        builder=builder, builder_args=args, grid=grid, hydration=mix is not None,
        van_breugel=mix is not None and mix.heat_capacity is None, soil=soil,
        concrete=concrete.astype(float), radius_profile=profile is not None,
        node_radius=prof["node_radius"], layer=prof["layer"],
        shaft_layer=prof["shaft_layer"], width=float(prof["width"]),
        air_times=np.zeros(0) if air_times is None else air_times,
        reference_temperature=float(ref),
        centre_nodes=centre, surface_nodes=surface,
        peak_mask=grid.node & nominal, symmetry_factor=float(symmetry), dims=dims)


def thermal_slab(thickness: float = 2.0, spacing: float = 0.02,
                 conductivity: float = 2.0, density: float = 2400.0,
                 specific_heat: float = 1000.0, heat_rate: float = 1000.0,
                 face_temperature: float = 0.0, initial_temperature: float = 0.0
                 ) -> Scene:
    """A slab between faces held at ``face_temperature`` (z = 0 and z = thickness),
    periodic sideways, with constant generation ``heat_rate`` (W/m^3) from t = 0.
    The spacing is adjusted (by < 1 layer) so that an even number of lattice layers
    fits the thickness exactly; ``config.grid.spacing`` is the one used."""
    for name, value in (("thickness", thickness), ("spacing", spacing),
                        ("conductivity", conductivity), ("density", density),
                        ("specific_heat", specific_heat)):
        checks.positive(name, value)
    checks.non_negative("heat_rate", heat_rate, unit("heat_rate"))
    layers = max(2, 2 * int(round(thickness / (spacing / SQRT2) / 2)))
    d = thickness * SQRT2 / layers
    grid = build_grid(
        d, (0.0, 0.0, 0.0), (2, 2, layers + 1),
        inside_fn=lambda p: np.ones(len(p), bool),
        air_fn=lambda p: np.zeros(len(p), bool),
        fixed_fn=lambda idx, p: (idx[:, 2] == 0) | (idx[:, 2] == layers),
        periodic=(True, True, False))
    dims = (("geometry", "slab"), ("thickness", float(thickness)),
            ("period", 2 * d / SQRT2))
    config = _config("thermal_slab", _args(
        thickness=thickness, spacing=spacing, conductivity=conductivity,
        density=density,
        specific_heat=specific_heat, heat_rate=heat_rate,
        face_temperature=face_temperature, initial_temperature=initial_temperature),
        grid, np.ones(grid.shape), dims, symmetry=1.0)
    params = _params(conductivity, density * specific_heat, heat_rate, 0.0, 0.0)
    temp = np.where(grid.fixed, face_temperature, initial_temperature)
    return Scene(config, params, initial_state(grid.shape, temp))


def thermal_cylinder(radius: float = 0.9, length: float = 0.5, spacing: float = 0.05,
                     conductivity: float = 2.0, density: float = 2400.0,
                     specific_heat: float = 1000.0, heat_rate: float = 0.0,
                     h_conv: float = 10.0, ambient_temperature: float = 0.0,
                     initial_temperature: float = 0.0,
                     ends: str = "insulated") -> Scene:
    """A solid cylinder (axis x = y = 0, z from 0 to length) cooling by convection
    (``h_conv`` W/(m^2 K) to ``ambient_temperature``) at its side; ``ends``
    "insulated" (symmetry planes) or "convective". Spacing adjusted to fit length."""
    for name, value in (("radius", radius), ("length", length), ("spacing", spacing),
                        ("conductivity", conductivity), ("density", density),
                        ("specific_heat", specific_heat)):
        checks.positive(name, value)
    checks.non_negative("h_conv", h_conv, unit("h_conv"))
    checks.choice("ends", ends, ("insulated", "convective"))
    layers = max(1, int(round(length / (spacing / SQRT2))))
    d = length * SQRT2 / layers
    u = d / SQRT2
    nx = int(np.floor(radius / u + 1e-9)) + 1
    eps = 1e-9 * radius

    def inside(p):
        return (np.hypot(p[:, 0], p[:, 1]) <= radius + eps) & (p[:, 2] >= -eps) & (
            p[:, 2] <= length + eps)

    insulated = ends == "insulated"
    grid = build_grid(d, (0.0, 0.0, 0.0), (nx, nx, layers + 1), inside_fn=inside,
                      air_fn=lambda p: ~inside(p),
                      mirror_low=(True, True, insulated),
                      mirror_high=(False, False, insulated))
    dims = (("geometry", "cylinder"), ("radius", float(radius)),
            ("length", float(length)))
    config = _config("thermal_cylinder", _args(
        radius=radius, length=length, spacing=spacing, conductivity=conductivity,
        density=density, specific_heat=specific_heat, heat_rate=heat_rate,
        h_conv=h_conv, ambient_temperature=ambient_temperature,
        initial_temperature=initial_temperature, ends=ends),
        grid, grid.node.astype(float), dims, pairs=True)
    params = _params(conductivity, density * specific_heat, heat_rate, h_conv,
                     float(ambient_temperature))
    return Scene(config, params, initial_state(grid.shape, float(initial_temperature)))


def drilled_shaft(length: float = 10.0, diameter: float = 1.2, spacing: float = 0.05,
                  mix: Mix | None = None, soil: Soil | None = None,
                  air_temperature=25.0, h_conv: float = 10.0,
                  placement_temperature: float = 25.0,
                  interface_width: float = 0.125) -> Scene:
    """A curing drilled shaft in soil (quarter model).

    The soil reaches ``soil.extent`` beyond the shaft surface and
    ``soil.depth_below_toe`` below the toe; its outer faces are held at
    ``soil.temperature`` and the ground surface z = 0 (soil and shaft head) convects
    with ``h_conv`` to ``air_temperature`` (degC, or a series {"times", "values"},
    see ``daily_cycle``). The concrete fraction of a node is
    ``sigmoid((R(z) - r)/w)``, ``w = interface_width * spacing``, with the radius per
    lattice layer in ``params["radius"]`` (m), so a local change of radius is
    differentiable.
    """
    mix = Mix() if mix is None else mix
    soil = Soil() if soil is None else soil
    if not isinstance(mix, Mix) or not isinstance(soil, Soil):
        raise InputError("mix must be a dshaft.thermal.Mix and soil a "
                         "dshaft.thermal.Soil")
    for name, value in (("length", length), ("diameter", diameter),
                        ("spacing", spacing),
                        ("interface_width", interface_width)):
        checks.positive(name, value, "m" if name != "interface_width" else "")
    checks.non_negative("h_conv", h_conv, unit("h_conv"))
    checks.in_range("placement_temperature", placement_temperature, -10.0, 60.0)
    air_times, air_values = air_series(air_temperature)
    r_shaft = diameter / 2.0
    u = spacing / SQRT2
    half = r_shaft + soil.extent
    nx = int(np.floor(half / u + 1e-9)) + 1
    nz = int(np.floor((length + soil.depth_below_toe) / u + 1e-9)) + 1
    z0 = -(nz - 1) * u
    eps = 1e-9 * spacing
    xmax = (nx - 1) * u

    def inside(p):
        return (np.abs(p[:, 0]) <= xmax + eps) & (np.abs(p[:, 1]) <= xmax + eps) & (
            p[:, 2] >= z0 - eps) & (p[:, 2] <= eps)

    grid = build_grid(
        spacing, (0.0, 0.0, z0), (nx, nx, nz), inside_fn=inside,
        air_fn=lambda p: p[:, 2] > eps,
        fixed_fn=lambda idx, p: (idx[:, 0] == nx - 1) | (idx[:, 1] == nx - 1)
        | (idx[:, 2] == 0),
        mirror_low=(True, True, False))
    pos = grid.positions()
    node_r = np.hypot(pos[..., 0], pos[..., 1])
    layer_z = z0 + u * np.arange(nz)
    shaft_layer = (layer_z >= -length - eps).astype(float)
    layer = np.broadcast_to(np.arange(nz), grid.shape).copy()
    width = interface_width * spacing
    profile = {"node_radius": node_r, "layer": layer,
               "shaft_layer": shaft_layer[layer], "width": width}
    phi = 1.0 / (1.0 + np.exp(-(r_shaft - node_r) / width)) * shaft_layer[layer]
    dims = (("geometry", "shaft"), ("radius", float(r_shaft)),
            ("length", float(length)),
            ("half_width", float(xmax)), ("bottom", float(z0)))
    config = _config("drilled_shaft", _args(
        length=length, diameter=diameter, spacing=spacing, mix=mix, soil=soil,
        air_temperature=air_temperature, h_conv=h_conv,
        placement_temperature=placement_temperature, interface_width=interface_width),
        grid, phi, dims, mix=mix, soil=True, profile=profile, air_times=air_times,
        pairs=True,
        ref=mix.reference_temperature)
    params = _params(mix.k_u, mix.heat_capacity or 0.0, 0.0, h_conv, air_values,
                     mix=mix, soil=soil, radius=np.full(nz, r_shaft))
    temp = np.where(phi > 0.5, placement_temperature, soil.temperature)
    return Scene(config, params, initial_state(grid.shape, temp))


def adiabatic_block(mix: Mix, placement_temperature: float = 20.0,
                    cells: int = 2) -> Scene:
    """A periodic block of concrete with no boundary: the adiabatic curing case
    (verification only; not part of ``__all__``)."""
    grid = build_grid(0.05, (0.0, 0.0, 0.0), (2 * cells,) * 3,
                      inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: np.zeros(len(p), bool), periodic=(True,) * 3)
    dims = (("geometry", "block"),)
    config = _config("adiabatic_block", _args(mix=mix), grid, np.ones(grid.shape), dims,
                     mix=mix, symmetry=1.0, ref=mix.reference_temperature)
    params = _params(mix.k_u, mix.heat_capacity or 0.0, 0.0, 0.0, 0.0, mix=mix)
    temp = float(placement_temperature)
    return Scene(config, params, initial_state(grid.shape, temp))


def periodic_block(cells: int, spacing: float, conductivity: float, rho_c: float,
                   temperature_fn=None) -> Scene:
    """A fully periodic cube of ``cells`` cubic cells per side with constant
    properties and initial field ``temperature_fn(pos (..., 3))`` (verification)."""
    grid = build_grid(spacing, (0.0, 0.0, 0.0), (2 * cells,) * 3,
                      inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: np.zeros(len(p), bool), periodic=(True,) * 3)
    dims = (("geometry", "block"),)
    config = _config("periodic_block", _args(cells=cells, spacing=spacing), grid,
                     np.ones(grid.shape), dims, symmetry=1.0)
    params = _params(conductivity, rho_c, 0.0, 0.0, 0.0)
    temp = 0.0 if temperature_fn is None else np.where(
        grid.node, temperature_fn(grid.positions()), 0.0)
    return Scene(config, params, initial_state(grid.shape, temp))
