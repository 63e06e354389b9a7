"""Thermal scene builders: ``drilled_shaft``, ``thermal_slab``, ``thermal_cylinder``.

Coordinates in metres, temperatures in degC, time in s. ``drilled_shaft`` has its
axis on x = y = 0, head at z = 0 (the ground surface) and toe at z = -length;
``thermal_cylinder`` its axis on x = y = 0 from z = 0 to z = length; ``thermal_slab``
its faces at z = 0 and z = thickness, periodic sideways. Shaft and cylinder are
modelled as a quarter (insulated symmetry planes x = 0 and y = 0, see
``geometry``), the shaft in full 3-D on request (``symmetry="full"``); energies and
the summary refer to the whole body. The parameters a
scene carries are those of the thermal terms it uses, with their units, as
declared in ``dshaft.thermal.materials.TERMS`` (``dshaft.params`` kind "thermal").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dshaft import checks
from dshaft.errors import InputError
from dshaft.lattice import SQRT2
from dshaft.params import unit
from dshaft.scene import Scene
from dshaft.thermal import cut_cells, fraction
from dshaft.thermal.air import air_series
from dshaft.thermal.config import ThermalConfig, initial_state
from dshaft.thermal.geometry import build_grid
from dshaft.thermal.hydration import Mix, Soil, from_table
from dshaft.thermal.materials import SoilLayer, scene_params, soil_layer_index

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


def _pairs(grid, concrete, directions=(0.0,)):
    """(centre, surface) flat indices, per direction theta (degrees) and layer: the
    concrete nodes nearest to and farthest from the axis in the strip along the
    half-axis at theta (``0 <= y' <= u``, ``x' >= 0`` in coordinates turned by
    theta; for theta = 0 the strip next to y = 0, x >= 0)."""
    pos = grid.positions()
    eps = 1e-9 * grid.unit
    r = np.hypot(pos[..., 0], pos[..., 1])
    nx, ny, nz = grid.shape
    centres, surfaces = [], []
    for theta in directions:
        c, s = np.cos(np.radians(theta)), np.sin(np.radians(theta))
        along = c * pos[..., 0] + s * pos[..., 1]
        across = -s * pos[..., 0] + c * pos[..., 1]
        strip = (along >= -eps) & (across >= -eps) & (across <= grid.unit + eps)
        flat_sel = (grid.node & concrete & strip).reshape(nx * ny, nz)
        flat_r = r.reshape(nx * ny, nz)
        inner = np.argmin(np.where(flat_sel, flat_r, np.inf), axis=0)
        outer = np.argmax(np.where(flat_sel, flat_r, -np.inf), axis=0)
        layers = np.flatnonzero(flat_sel.sum(0) >= 2)
        centres.append(inner[layers] * nz + layers)
        surfaces.append(outer[layers] * nz + layers)
    return (np.concatenate(centres).astype(np.int64),
            np.concatenate(surfaces).astype(np.int64))


def _config(builder, args, grid, concrete, dims, mix=None, soil=False, profile=None,
            air_times=None, symmetry=4.0, pairs=False, ref=21.0, directions=(0.0,),
            soil_layer=None):
    nominal = concrete > 0.5
    centre, surface = (_pairs(grid, nominal, directions) if pairs
                       else (np.zeros(0, np.int64), np.zeros(0, np.int64)))
    return ThermalConfig(
        builder=builder, builder_args=args, grid=grid, hydration=mix is not None,
        van_breugel=mix is not None and mix.heat_capacity is None, soil=soil,
        concrete=concrete.astype(float),
        air_times=np.zeros(0) if air_times is None else air_times,
        reference_temperature=float(ref),
        centre_nodes=centre, surface_nodes=surface,
        peak_mask=grid.node & nominal, symmetry_factor=float(symmetry), dims=dims,
        profile=profile,
        soil_layer=(np.zeros(0, np.int64) if soil_layer is None
                    else np.asarray(soil_layer, np.int64)))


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
                     ends: str = "insulated", surface: str = "cut") -> Scene:
    """A solid cylinder (axis x = y = 0, z from 0 to length) cooling by convection
    (``h_conv`` W/(m^2 K) to ``ambient_temperature``) at its side; ``ends``
    "insulated" (symmetry planes through the end layers: a slice of a long
    cylinder) or "convective". Spacing adjusted to fit length.

    ``surface`` "cut": the boundary nodes follow the true surface (cut cells,
    ``dshaft.thermal.cut_cells``: volume, face and area fractions, the film in
    series with conduction to the surface); "staircase": nodes in or out, a
    staircase estimate of the area (``geometry.surface_area``), the ends' layers
    holding full cells."""
    for name, value in (("radius", radius), ("length", length), ("spacing", spacing),
                        ("conductivity", conductivity), ("density", density),
                        ("specific_heat", specific_heat)):
        checks.positive(name, value)
    checks.non_negative("h_conv", h_conv, unit("h_conv"))
    checks.choice("ends", ends, ("insulated", "convective"))
    checks.choice("surface", surface, ("cut", "staircase"))
    layers = max(1, int(round(length / (spacing / SQRT2))))
    d = length * SQRT2 / layers
    u = d / SQRT2
    insulated = ends == "insulated"
    if surface == "cut":
        distance = _cylinder_distance(radius, None if insulated else length)
        # Sites out to the last cell that meets the surface (and, for convective
        # ends, two layers beyond each end: an even shift keeps node (0, 0, 0)).
        nx = int(np.ceil((radius + cut_cells.reach(u)) / u + 1e-9))
        below = 0 if insulated else 2
        grid = build_grid(d, (0.0, 0.0, -below * u), (nx, nx, layers + 1 + 2 * below),
                          distance_fn=distance, mirror_low=(True, True, insulated),
                          mirror_high=(False, False, insulated))
    else:
        nx = int(np.floor(radius / u + 1e-9)) + 1
        eps = 1e-9 * radius

        def inside(p):
            return (np.hypot(p[:, 0], p[:, 1]) <= radius + eps) & (p[:, 2] >= -eps) & (
                p[:, 2] <= length + eps)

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
        initial_temperature=initial_temperature, ends=ends, surface=surface),
        grid, grid.node.astype(float), dims, pairs=True)
    params = _params(conductivity, density * specific_heat, heat_rate, h_conv,
                     float(ambient_temperature))
    return Scene(config, params, initial_state(grid.shape, float(initial_temperature)))


def _cylinder_distance(radius: float, length: float | None):
    """Signed distance (m, negative inside) to the cylinder r = radius, z in [0,
    length] (an infinite one for ``length`` None): exact inside and outside."""
    def distance(p):
        radial = np.hypot(p[:, 0], p[:, 1]) - radius
        if length is None:
            return radial
        axial = np.maximum(-p[:, 2], p[:, 2] - length)
        outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
        return np.minimum(np.maximum(radial, axial), 0.0) + outside

    return distance


def drilled_shaft(length: float = 10.0, diameter: float = 1.2, spacing: float = 0.05,
                  mix: Mix | None = None, soil=None,
                  air_temperature=25.0, h_conv: float = 10.0,
                  placement_temperature: float = 25.0,
                  interface_width: float = 0.25, symmetry: str = "quarter",
                  sectors=None, band: float | None = None) -> Scene:
    """A curing drilled shaft in soil.

    symmetry: "quarter" (default; the part x, y >= 0 with insulated mirror planes
    x = 0 and y = 0, energies times 4) or "full" (the whole section, x and y from
    -half_width to +half_width: one-sided defects, dipping layers, off-centre
    cages). The soil reaches ``extent`` beyond the shaft surface and
    ``depth_below_toe`` below the toe; its outer faces are held at the far-field
    temperature and the ground surface z = 0 (soil and shaft head) convects with
    ``h_conv`` to ``air_temperature`` (degC, or a series {"times", "values"}, see
    ``daily_cycle``).

    soil: a ``Soil`` (one soil: extent, depth below the toe, far-field and initial
    temperature, k and rho c), or layered ground: a sequence whose first item is
    that ``Soil`` (its k and rho c are the top layer's) followed by
    ``SoilLayer``s (``dshaft.thermal.SoilLayer``: top depth, k, rho c, dip), in
    order of their top at the axis; each site takes the layer its centre lies in
    (no sub-cell fraction across layer boundaries). Items may be tables (dicts of
    the fields) as a scene file gives them. Then ``params["soil_k"]`` and
    ``["soil_rho_c"]`` are (n_layers,) arrays. Dipping layers need "full".

    The concrete fraction of a node is the volume fraction of its Voronoi cell
    inside the shaft ``r < R(z, theta)`` above the toe (``dshaft.thermal.fraction``:
    88 samples per cell, a quintic smoothstep of half-width ``w = interface_width
    * spacing``), smooth and differentiable in ``params["radius"]`` (m): (n_z,) per
    lattice layer, or (n_z, S) with ``sectors`` (an int S for the angles 360 k / S,
    or ascending angles in [0, 360) degrees; periodic linear in angle between
    them). In a quarter model the sector angles must be symmetric about x = 0 and
    y = 0 (e.g. 4 or 8 sectors) and the model uses the radii's mirror-symmetric
    part; other sets need "full". band (m, default a quarter of the radius, within
    the soil): how far a radius may move from the nominal D/2; nodes beyond the
    band get 0 or 1 without samples, ``dshaft.run`` refuses radii outside it and
    traced ones are clipped to it. The initial temperature is the placement and
    soil temperatures blended by the nominal fraction.
    """
    mix = Mix() if mix is None else mix
    soil, layers = _ground(Soil() if soil is None else soil)
    if not isinstance(mix, Mix):
        raise InputError("mix must be a dshaft.thermal.Mix")
    for name, value in (("length", length), ("diameter", diameter),
                        ("spacing", spacing),
                        ("interface_width", interface_width)):
        checks.positive(name, value, "m" if name != "interface_width" else "")
    checks.non_negative("h_conv", h_conv, unit("h_conv"))
    checks.in_range("placement_temperature", placement_temperature, -10.0, 60.0)
    checks.choice("symmetry", symmetry, ("quarter", "full"))
    full = symmetry == "full"
    angles = np.zeros(0) if sectors is None else fraction.sector_angles(sectors)
    images = fraction.mirror_images(angles) if angles.size else np.zeros((1, 0))
    if not full and images is None:
        raise InputError(f"sectors at {angles.tolist()} degrees are not symmetric "
                         "about x = 0 and y = 0, as a quarter model needs: use "
                         "symmetry='full' (or 4, 8, ... sectors)")
    if full and angles.size:
        images = np.arange(angles.size)[None]
    if not full and any(layer.dip > 0 for layer in layers):
        raise InputError("a dipping SoilLayer breaks the quarter model's mirror "
                         "symmetry: use symmetry='full'")
    air_times, air_values = air_series(air_temperature)
    r_shaft = diameter / 2.0
    u = spacing / SQRT2
    width = interface_width * spacing
    nx = int(np.floor((r_shaft + soil.extent) / u + 1e-9)) + 1
    nz = int(np.floor((length + soil.depth_below_toe) / u + 1e-9)) + 1
    z0 = -(nz - 1) * u
    xmax = (nx - 1) * u
    band = _band(band, r_shaft, xmax - u - width)
    grid = _shaft_grid(spacing, nx, nz, full)
    profile, phi = fraction.build(grid, r_shaft, length, band, width, angles, images)
    soil_layer = (soil_layer_index(layers, grid.positions()) if layers else None)
    dims = (("geometry", "shaft"), ("radius", float(r_shaft)),
            ("length", float(length)),
            ("half_width", float(xmax)), ("bottom", float(z0)),
            ("symmetry", symmetry))
    config = _config("drilled_shaft", _args(
        length=length, diameter=diameter, spacing=spacing, mix=mix,
        soil=soil if not layers else [soil, *layers],
        air_temperature=air_temperature, h_conv=h_conv,
        placement_temperature=placement_temperature, interface_width=interface_width,
        symmetry=symmetry, sectors=sectors, band=band),
        grid, phi, dims, mix=mix, soil=True, profile=profile, air_times=air_times,
        pairs=True, ref=mix.reference_temperature, symmetry=1.0 if full else 4.0,
        directions=(0.0, 90.0, 180.0, 270.0) if full else (0.0,),
        soil_layer=soil_layer)
    params = _params(mix.k_u, mix.heat_capacity or 0.0, 0.0, h_conv, air_values,
                     mix=mix, soil=soil, radius=np.full(profile.radius_shape, r_shaft))
    if layers:
        params["soil_k"] = np.array([soil.conductivity]
                                    + [layer.conductivity for layer in layers])
        params["soil_rho_c"] = np.array([soil.heat_capacity]
                                        + [layer.heat_capacity for layer in layers])
    temp = phi * placement_temperature + (1.0 - phi) * soil.temperature
    return Scene(config, params, initial_state(grid.shape, temp))


def _shaft_grid(spacing, nx, nz, full):
    """The shaft's grid: ``nx`` layers from the axis out (the quarter, mirror planes
    x = 0 and y = 0) or ``2 nx - 1`` across (full); ``nz`` layers from the bottom
    up to the ground surface z = 0; the outer and bottom faces fixed."""
    u = spacing / SQRT2
    eps = 1e-9 * spacing
    z0 = -(nz - 1) * u
    xmax = (nx - 1) * u
    n = 2 * nx - 1 if full else nx
    x0 = -xmax if full else 0.0

    def inside(p):
        return (np.abs(p[:, 0]) <= xmax + eps) & (np.abs(p[:, 1]) <= xmax + eps) & (
            p[:, 2] >= z0 - eps) & (p[:, 2] <= eps)

    def fixed(idx, p):
        side = (idx[:, 0] == n - 1) | (idx[:, 1] == n - 1) | (idx[:, 2] == 0)
        return side | (idx[:, 0] == 0) | (idx[:, 1] == 0) if full else side

    # Full: the quarter's lattice (x = y = 0 on the node parity of the quarter's
    # origin, since nx - 1 is added to both indices).
    return build_grid(spacing, (x0, x0, z0), (n, n, nz), inside_fn=inside,
                      air_fn=lambda p: p[:, 2] > eps, fixed_fn=fixed,
                      mirror_low=(not full, not full, False))


def _band(band, radius, room):
    """The band (m) a radius may move in: ``band``, or by default a quarter of the
    radius within the ``room`` the soil leaves (m beyond the nominal radius)."""
    if band is None:
        band = min(0.25 * radius, room - radius)
        if band <= 0:
            raise InputError(f"soil.extent leaves no room for the shaft's radius "
                             f"band (needs > {room - radius + 1e-3:.3g} m more); "
                             "give a larger extent")
        return float(band)
    checks.positive("band", band, "m")
    checks.in_range("band", band, 0.0, radius, low_open=True, high_open=True)
    if radius + band > room:
        raise InputError(f"band={band!r} m reaches beyond the soil: radius + band "
                         f"must stay below {room:.4g} m (the fixed faces less one "
                         "cell); give a larger soil extent or a smaller band")
    return float(band)


def _ground(soil):
    """(Soil, [SoilLayer, ...]) from ``drilled_shaft``'s ``soil`` argument."""
    items = [soil] if isinstance(soil, (Soil, dict)) else soil
    try:
        items = list(items)
    except TypeError:
        raise InputError(f"soil must be a dshaft.thermal.Soil or a sequence of a Soil "
                         f"and SoilLayers, got {type(soil).__name__}") from None
    if not items:
        raise InputError("soil is an empty sequence: give a Soil first")
    first = (from_table("Soil", items[0], where="soil[0]")
             if isinstance(items[0], dict) else items[0])
    if not isinstance(first, Soil):
        raise InputError("soil must be a dshaft.thermal.Soil, or a sequence that "
                         f"starts with one, not {type(first).__name__}")
    layers = []
    for k, item in enumerate(items[1:], start=1):
        if isinstance(item, dict):
            checks.unknown_keys(f"soil[{k}]", item,
                                [f.name for f in dataclasses.fields(SoilLayer)])
            item = SoilLayer(**item)
        if not isinstance(item, SoilLayer):
            raise InputError(f"soil[{k}] must be a dshaft.thermal.SoilLayer, not "
                             f"{type(item).__name__}")
        if layers and item.top <= layers[-1].top:
            raise InputError(f"soil[{k}].top={item.top!r} m must be deeper than "
                             f"soil[{k - 1}].top={layers[-1].top!r} m (layers in "
                             "order of depth)")
        layers.append(item)
    return first, layers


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
