"""Synthetic thermal integrity profiling (TIP) records, made without "inverse
crime": by another discretisation than the inversion's (``inverse.tip_model``
runs the full-3-D ``drilled_shaft`` at spacing ~0.1 m, 0.8 m of soil round and
below the shaft, one radius sector per wire), with Gaussian reading noise.

- ``Anomaly``: a band of the shaft over ``[top, top + thickness]`` whose
  cross-section changes by ``area_change`` (a fraction of the nominal section,
  negative for a neck or an inclusion, positive for a bulge), round the whole
  circumference or on one side: centred at ``angle`` over ``half_width``.
- ``TipShaft``: the truth of one shaft: geometry, anomalies, the cage (diameter,
  offset, wires and their angles), the true and the as-designed mix, the soil, the
  site and when the wires are read.
- ``record(shaft, ...)``: one forward run (``drilled_shaft(..., symmetry="full",
  sectors=SECTORS)`` at ``SPACING``, ``SOIL_EXTENT`` of soil round the shaft and
  ``BELOW_TOE`` under it, the anomalies in ``params["radius"]``), read by
  ``cage_probes`` at the wires, plus noise: a ``TipRecord``. ``truth(shaft, ...)``
  gives the radius that run had, per lattice layer and sector, and the derived
  truths (effective radius, cover per wire, poured volume).
- ``write_tip_csv`` (from ``inverse.tip_records``), ``write_truth`` /
  ``read_truth``: a record as ``load_tip`` reads it, its truth in the sidecar
  ``<name>.truth.json``.
- ``EXAMPLES``: the shafts of ``examples/records/tip_*.csv`` (intact, a 10 %
  neck, a cage 50 mm off-centre, a one-sided inclusion);
  ``catalogue(seed)``: the TIP benchmark's shafts; ``prior_for(shaft, seed)``
  what an engineer would be told about one.

The one-sided window. Round the circumference the local section changes by
``local w(phi)``, ``w`` 1 within ``half_width - TAPER / 2`` of ``angle``, 0 beyond
``half_width + TAPER / 2``, a half-cosine between; its mean over the circle is
``half_width / 180`` exactly, so ``local = area_change * 180 / half_width`` and the
cross-section's area changes by ``area_change``. The radius is
``r(z, phi) = R sqrt(1 + sum_a local_a w_a(phi) c_a(z))``, ``c_a`` the share of a
lattice layer's thickness inside the band (so a band's top and thickness act to
a fraction of a layer). The scene interpolates the sectors' radii linearly in
angle; ``truth`` reports the area of that interpolated section.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import jax
import numpy as np

import dshaft
from dshaft import checks
from dshaft._util import working_dtype
from dshaft.errors import InputError
from dshaft.lattice import SQRT2
from dshaft.scenes.thermal import drilled_shaft
from dshaft.thermal.config import device_geometry
from dshaft.thermal.hydration import Mix, Soil
from dshaft.thermal.materials import concrete_fraction
from dshaft.thermal.run import cage_probes
from dshaft.thermal.step import critical_dt
from inverse.synthetic import truth_path
from inverse.tip_records import (  # noqa: F401 (write_tip_csv: re-exported)
    TipRecord,
    estimate_noise,
    write_tip_csv,
)

HOUR = 3600.0
# The truth's lattice spacing, m: 1.5 times finer than an inversion's 0.1 m (a
# record in under a minute on two cores, see ``record``). Against 0.1 m the
# intact example's readings differ by 0.12 C rms, mostly a uniform 0.1 C.
SPACING = 0.065
SECTORS = 24  # radius sectors of the truth (15 deg): a one-sided band is resolved
SOIL_EXTENT = 1.2  # m of soil beyond the surface (the inversion models 0.8 m)
BELOW_TOE = 1.2  # m of soil below the toe (the inversion: 0.8 m)
EVERY = 0.3  # m between a wire's sensors (ASTM D7949 practice)
NOISE = 0.1  # degC, the reading noise's standard deviation
TAPER = 30.0  # deg, the one-sided window's cosine edge
SAMPLE_EVERY = 900.0  # s, the logger's interval: record times are multiples of it


@dataclasses.dataclass(frozen=True)
class Anomaly:
    """One band of changed cross-section (module docstring).

    top: m below the head. thickness: m. area_change: fraction of the nominal
    cross-section (-0.1 a 10 % neck, +0.1 a 10 % bulge). angle: degrees, the centre
    of a one-sided anomaly (None: round the whole circumference). half_width:
    degrees, its half-width (the whole circle's share is ``half_width / 180``).
    """

    top: float
    thickness: float
    area_change: float
    angle: float | None = None
    half_width: float = 180.0

    def __post_init__(self):
        checks.scalars(top=self.top, thickness=self.thickness,
                       area_change=self.area_change, half_width=self.half_width)
        checks.non_negative("Anomaly.top", self.top, "m")
        checks.positive("Anomaly.thickness", self.thickness, "m")
        if self.angle is None:
            if self.half_width != 180.0:
                raise InputError(f"Anomaly.half_width={self.half_width!r} needs an "
                                 "angle (a full-circumference anomaly has 180)")
        else:
            checks.scalars(angle=self.angle)
            checks.in_range("Anomaly.half_width", self.half_width, TAPER / 2,
                            180.0 - TAPER / 2)
        if not self.area_change != 0.0 or not 1.0 + self.local > 0.0:
            raise InputError(
                f"Anomaly.area_change={self.area_change!r} must be non-zero and above "
                f"{-self.share:.3g} (the local section, area change / "
                f"{self.share:.3g} of the circle, cannot lose all its area)")

    @property
    def one_sided(self) -> bool:
        return self.angle is not None

    @property
    def share(self) -> float:
        """The circle's share the anomaly covers, ``half_width / 180``."""
        return self.half_width / 180.0

    @property
    def local(self) -> float:
        """The local section's change within the window's flat top."""
        return self.area_change / self.share

    def window(self, angles_deg) -> np.ndarray:
        """w(phi) at ``angles_deg`` (module docstring): 1 round a full anomaly."""
        phi = np.asarray(angles_deg, np.float64)
        if self.angle is None:
            return np.ones_like(phi)
        off = np.abs((phi - self.angle + 180.0) % 360.0 - 180.0)
        edge = np.clip((off - (self.half_width - TAPER / 2)) / TAPER, 0.0, 1.0)
        return 0.5 * (1.0 + np.cos(np.pi * edge))

    def coverage(self, depth, layer: float) -> np.ndarray:
        """The share of each layer ``[depth - layer/2, depth + layer/2]`` (m) inside
        the band."""
        depth = np.asarray(depth, np.float64)
        lo = np.maximum(depth - layer / 2, self.top)
        hi = np.minimum(depth + layer / 2, self.top + self.thickness)
        return np.clip(hi - lo, 0.0, None) / layer


@dataclasses.dataclass(frozen=True)
class TipShaft:
    """The truth of one synthetic TIP shaft.

    length, diameter: m. anomalies: ``Anomaly`` tuple. cage_diameter: m (the wires
    sit on it; the default leaves 75 mm of cover on a 1.2 m shaft). cage_offset:
    (dx, dy) m, the cage centre from the shaft axis. wires: how many. angles:
    degrees per wire on the cage (None: evenly spaced from 0; ``wire_angles``).
    mix: the true ``Mix``; design: the as-designed one, what the engineer is told
    (None: ``mix``; ``designed_mix``). soil: the ``Soil``
    (its extent and depth below the toe are the record's: ``SOIL_EXTENT``,
    ``BELOW_TOE``). placement_temperature, air_temperature: degC. h_conv: W/(m^2 K)
    at the head. time_h: when the wires are read, h after the pour.
    """

    name: str
    length: float = 10.0
    diameter: float = 1.2
    anomalies: tuple = ()
    cage_diameter: float = 1.05
    cage_offset: tuple = (0.0, 0.0)
    wires: int = 4
    angles: tuple | None = None
    mix: Mix = dataclasses.field(default_factory=Mix)
    design: Mix | None = None
    soil: Soil = dataclasses.field(default_factory=Soil)
    placement_temperature: float = 25.0
    air_temperature: float = 25.0
    h_conv: float = 10.0
    time_h: float = 24.0

    def __post_init__(self):
        checks.scalars(length=self.length, diameter=self.diameter,
                       time_h=self.time_h, h_conv=self.h_conv)
        checks.positive("TipShaft.length", self.length, "m")
        checks.positive("TipShaft.diameter", self.diameter, "m")
        checks.in_range("TipShaft.time_h", self.time_h, 0.0, 28 * 24.0, low_open=True)
        cage = self.cage_diameter
        checks.in_range("TipShaft.cage_diameter", cage, 0.0, self.diameter,
                        low_open=True, high_open=True)
        offset = tuple(float(v) for v in self.cage_offset)
        if len(offset) != 2 or math.hypot(*offset) + cage / 2 >= self.diameter / 2:
            raise InputError(f"TipShaft.cage_offset={self.cage_offset!r} m must be "
                             f"(dx, dy) keeping the cage (radius {cage / 2:.3f} m) "
                             f"inside the shaft (radius {self.diameter / 2:.3f} m)")
        if isinstance(self.wires, bool) or int(self.wires) != self.wires or self.wires < 1:
            raise InputError(f"TipShaft.wires={self.wires!r} must be a whole number "
                             ">= 1")
        angles = (None if self.angles is None
                  else tuple(float(a) for a in self.angles))
        if angles is not None and len(angles) != self.wires:
            raise InputError(f"TipShaft.angles has {len(angles)} angles for "
                             f"{self.wires} wires: give one per wire")
        anomalies = tuple(a if isinstance(a, Anomaly) else Anomaly(**a)
                          for a in self.anomalies)
        for a in anomalies:
            if a.top + a.thickness > self.length + 1e-9:
                raise InputError(f"an anomaly at {a.top} m, {a.thickness} m thick, "
                                 f"reaches below the toe at {self.length} m")
        for name, value in (("cage_diameter", float(cage)), ("cage_offset", offset),
                            ("wires", int(self.wires)), ("angles", angles),
                            ("anomalies", anomalies)):
            object.__setattr__(self, name, value)

    @property
    def intact(self) -> bool:
        return not self.anomalies

    @property
    def radius(self) -> float:
        return self.diameter / 2.0

    @property
    def wire_angles(self) -> tuple:
        """Degrees per wire: ``angles``, or evenly spaced from 0."""
        if self.angles is not None:
            return self.angles
        return tuple(360.0 * k / self.wires for k in range(self.wires))

    @property
    def designed_mix(self) -> Mix:
        return self.mix if self.design is None else self.design

    def wire_points(self) -> np.ndarray:
        """(wires, 2) the wires' (x, y), m."""
        a = np.radians(self.wire_angles)
        r = self.cage_diameter / 2.0
        return np.stack([self.cage_offset[0] + r * np.cos(a),
                         self.cage_offset[1] + r * np.sin(a)], axis=1)

    def as_dict(self) -> dict:
        """The truth as plain JSON values (``TipShaft.from_dict`` reads it back)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> TipShaft:
        values = dict(values)
        values["anomalies"] = tuple(Anomaly(**a) for a in values.get("anomalies", ()))
        for key, kind in (("mix", Mix), ("design", Mix), ("soil", Soil)):
            if values.get(key) is not None:
                values[key] = kind(**values[key])
        for key in ("cage_offset", "angles"):
            if values.get(key) is not None:
                values[key] = tuple(values[key])
        return cls(**values)


# --- geometry -----------------------------------------------------------------


def sector_angles(sectors: int = SECTORS) -> np.ndarray:
    """(S,) degrees, evenly spaced from 0."""
    return 360.0 * np.arange(int(sectors)) / int(sectors)


def radius_array(shaft: TipShaft, depth, layer: float, angles_deg) -> np.ndarray:
    """(n, S) m: the radius at lattice layers of ``depth`` (n,) m below the head,
    ``layer`` m thick, and ``angles_deg`` (S,) (module docstring); the nominal
    radius below the toe and above the head."""
    depth = np.asarray(depth, np.float64)
    factor = np.ones((depth.size, np.size(angles_deg)))
    for a in shaft.anomalies:
        factor += a.local * np.outer(a.coverage(depth, layer), a.window(angles_deg))
    return shaft.radius * np.sqrt(factor)


def section_area(radius, angles_deg) -> np.ndarray:
    """(n,) m^2: the area inside the radius (n, S), taken linear in angle between
    the sectors (periodic): ``sum dphi (r_a^2 + r_a r_b + r_b^2) / 6``."""
    r = np.asarray(radius, np.float64)
    phi = np.radians(np.asarray(angles_deg, np.float64))
    dphi = np.diff(np.concatenate([phi, [phi[0] + 2 * np.pi]]))
    ra, rb = r, np.roll(r, -1, axis=-1)
    return np.sum(dphi * (ra**2 + ra * rb + rb**2), axis=-1) / 6.0


def _layers(scene):
    """(layer depths m below the head, layer thickness m) of a drilled_shaft scene."""
    g = scene.config.grid
    return -(g.origin[2] + g.unit * np.arange(g.shape[2])), float(g.unit)


def scene(shaft: TipShaft, spacing: float = SPACING, sectors: int = SECTORS):
    """The truth's ``drilled_shaft`` scene (full 3-D, ``sectors`` radius sectors,
    ``SOIL_EXTENT`` / ``BELOW_TOE`` of soil) with the anomalies in
    ``params["radius"]`` and the initial field placed by the concrete fraction of
    that radius (placement temperature in the concrete, the soil's outside)."""
    checks.positive("spacing", spacing, "m")
    soil = dataclasses.replace(shaft.soil, extent=SOIL_EXTENT,
                               depth_below_toe=BELOW_TOE)
    layer = spacing / SQRT2
    n_layers = math.floor((shaft.length + BELOW_TOE) / layer + 1e-9) + 1
    radius = radius_array(shaft, layer * np.arange(n_layers)[::-1], layer,
                          sector_angles(sectors))
    # The radius may move within the scene's band (default R / 4): wider where an
    # anomaly needs it, with a cell to spare.
    reach = float(np.max(np.abs(radius - shaft.radius)))
    band = reach + spacing if reach + spacing > 0.25 * shaft.radius else None
    base = drilled_shaft(length=shaft.length, diameter=shaft.diameter,
                         spacing=spacing, mix=shaft.mix, soil=soil,
                         air_temperature=shaft.air_temperature, h_conv=shaft.h_conv,
                         placement_temperature=shaft.placement_temperature,
                         symmetry="full", sectors=int(sectors), band=band)
    depth, _ = _layers(base)
    if depth.size != n_layers or not np.allclose(depth, layer * np.arange(n_layers)[::-1]):
        raise RuntimeError("drilled_shaft's layers are not where tip_synthetic "
                           "expects them (from the toe's soil up to the head)")
    sc = base.with_params(radius=radius)
    geom = device_geometry(sc.config, working_dtype(None))
    # (jitted: eager, the fraction's ops compile one by one, 7 s at 0.065 m)
    phi = np.asarray(jax.jit(concrete_fraction, static_argnums=0)(
        sc.config, sc.params, geom))
    temp = phi * shaft.placement_temperature + (1.0 - phi) * shaft.soil.temperature
    return sc.with_state(sc.state._replace(temperature=temp))


def truth(shaft: TipShaft, spacing: float = SPACING, sectors: int = SECTORS) -> dict:
    """What the record's run had, and the truths derived from it.

    Returns {"depth": (n,) m of the lattice layers from the head to the toe,
    "angles": (S,) deg, "radius": (n, S) m, "effective_radius": (n,) m (the
    radius of a circle of the interpolated section's area), "cover": (wires,) m
    (depth-mean distance from each wire to the surface along the radius through
    it), "cage_offset": (dx, dy) m, "pour_volume": m^3 (the true section
    integrated over the length), "anomalies": [{top, thickness, area_change, angle}]}.
    """
    layer = spacing / SQRT2
    n = math.floor(shaft.length / layer + 1e-9) + 1
    depth = layer * np.arange(n)
    angles = sector_angles(sectors)
    radius = radius_array(shaft, depth, layer, angles)
    area = section_area(radius, angles)
    points = shaft.wire_points()
    fine = np.linspace(0.0, shaft.length, 2001)
    reach = np.hypot(points[:, 0], points[:, 1])
    through = np.degrees(np.arctan2(points[:, 1], points[:, 0])) % 360.0
    surface = np.stack([radius_array(shaft, fine, 1e-6, [a])[:, 0] for a in through])
    # (exact: each window's mean over the circle is its share)
    volume = math.pi * shaft.radius**2 * (
        shaft.length + sum(a.area_change * a.thickness for a in shaft.anomalies))
    return {"depth": depth, "angles": angles, "radius": radius,
            "effective_radius": np.sqrt(area / np.pi),
            "cover": surface.mean(axis=1) - reach,
            "cage_offset": tuple(shaft.cage_offset), "pour_volume": volume,
            "anomalies": [{"top": a.top, "thickness": a.thickness,
                           "area_change": a.area_change, "angle": a.angle}
                          for a in shaft.anomalies]}


# --- records --------------------------------------------------------------------


def _record_times(shaft: TipShaft, times_h) -> np.ndarray:
    times = np.atleast_1d(np.asarray((shaft.time_h,) if times_h is None else times_h,
                                     np.float64)) * HOUR
    steps = times / SAMPLE_EVERY
    if np.any(times <= 0) or np.any(np.diff(times) <= 0) or np.any(
            np.abs(steps - np.round(steps)) > 1e-6):
        raise InputError(f"times_h={times_h!r} must be increasing, > 0 and whole "
                         f"multiples of {SAMPLE_EVERY / HOUR:g} h (the logger's "
                         "interval)")
    return np.round(steps) * SAMPLE_EVERY


@functools.lru_cache(maxsize=8)
def _clean(shaft: TipShaft, spacing: float, sectors: int, times: tuple):
    """(depth (n,) m, the wires' noiseless readings (n_times, n, wires) degC) of
    one run (read-only)."""
    sc = scene(shaft, spacing, sectors)
    cage_radius = shaft.cage_diameter / 2.0
    points = cage_probes(sc, cables=shaft.wires, cover=shaft.radius - cage_radius,
                         every=EVERY, offset=shaft.cage_offset,
                         angles=shaft.wire_angles)
    # Whole steps to each logger interval (dshaft.run would take one step longer
    # than the interval where the stability limit allows it).
    steps = math.ceil(SAMPLE_EVERY / (0.95 * critical_dt(sc.config, sc.params)))
    result = dshaft.run(sc, duration=times[-1], sample_every=SAMPLE_EVERY,
                        dt=SAMPLE_EVERY / steps, probes=points)
    t_run = np.asarray(result.times, np.float64)
    keep = [int(np.argmin(np.abs(t_run - t))) for t in times]
    if np.max(np.abs(t_run[keep] - np.asarray(times))) > 1.0:
        raise RuntimeError(f"the run sampled {t_run[keep]} s, not {times} s")
    n = len(points) // shaft.wires
    values = np.asarray(result.probes["temperature"], np.float64)[keep]
    depth = -np.asarray(points, np.float64)[:: shaft.wires, 2]
    out = (depth, values.reshape(len(times), n, shaft.wires))
    for a in out:
        a.setflags(write=False)
    return out


def record(shaft: TipShaft, spacing: float = SPACING, noise: float = NOISE,
           seed: int = 0, sectors: int = SECTORS, times_h=None) -> TipRecord:
    """The wires' readings of ``shaft``: one run of ``scene(shaft, spacing,
    sectors)`` to the last of ``times_h`` (h after the pour; default
    ``(shaft.time_h,)``, multiples of ``SAMPLE_EVERY``), read at ``cage_probes``
    on the cage (a sensor every ``EVERY`` m from the head to the toe; the field
    interpolated at each sensor), plus Gaussian noise of ``noise`` degC
    (``seed``). The record's noise is estimated from its readings, as ``load_tip``
    would from its CSV. Runs are cached, so other noises or seeds do not rerun.

    A 1.2 m x 10 m shaft at the default spacing (79 x 79 x 244 sites, 0.76 M
    nodes) to 24 h took 13-20 s of CPU, 27-45 s wall on the two shared cores
    (``examples/records/tip_make_records.py``); at 0.1 m, 2-9 s.
    """
    checks.non_negative("noise", noise, "degC")
    times = _record_times(shaft, times_h)
    depth, clean = _clean(shaft, float(spacing), int(sectors), tuple(times))
    rng = np.random.default_rng(seed)
    values = clean + noise * rng.standard_normal(clean.shape)
    wires = tuple(f"wire_{k + 1}" for k in range(shaft.wires))
    return TipRecord(depth=depth.copy(), temperature=values, wires=wires, times=times,
                     noise=estimate_noise(values, depth),
                     source=f"synthetic: {shaft.name} (drilled_shaft full 3-D, "
                            f"spacing={spacing:.3g} m, {sectors} sectors, "
                            f"noise {noise:g} C, seed {seed})")


# --- files ----------------------------------------------------------------------


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_truth(path, shaft: TipShaft, spacing: float = SPACING,
                sectors: int = SECTORS, **provenance) -> Path:
    """Write ``shaft``'s truth beside the record at ``path`` (``<name>.truth.json``):
    {"shaft": ``as_dict``, "truth": ``truth(shaft)``'s cover, cage offset, pour
    volume, anomalies and effective radius profile, "made_by": provenance}."""
    out = truth_path(path)
    derived = truth(shaft, spacing, sectors)
    keep = ("cover", "cage_offset", "pour_volume", "anomalies")
    body = {"shaft": shaft.as_dict(),
            "truth": {**{k: derived[k] for k in keep},
                      "radius_profile": {"depth": derived["depth"],
                                         "radius": derived["effective_radius"]}},
            "made_by": {"spacing": spacing, "sectors": sectors, **provenance}}
    out.write_text(json.dumps(_jsonable(body), indent=1) + "\n")
    return out


def read_truth(path) -> tuple[TipShaft, dict]:
    """(the ``TipShaft``, the rest of the sidecar) of a record or its sidecar."""
    path = Path(path)
    values = json.loads((path if path.name.endswith(".truth.json")
                         else truth_path(path)).read_text())
    return TipShaft.from_dict(values.pop("shaft")), values


# --- the shipped examples (examples/records/tip_*.csv) ----------------------------

_DESIGN = Mix(binder=400.0, w_cm=0.42)
_AS_POURED = dataclasses.replace(  # a little hotter and faster than designed
    _DESIGN, H_u=round(_DESIGN.parameters()["H_u"] * 1.03, -2),
    tau=round(_DESIGN.parameters()["tau"] * 0.95, 0),
    beta=round(_DESIGN.parameters()["beta"] * 1.02, 4))
_EXAMPLE = TipShaft("tip_intact", 10.0, 1.2, cage_diameter=1.05, wires=4,
                    mix=_AS_POURED, design=_DESIGN,
                    soil=Soil(conductivity=1.8, heat_capacity=2.2e6, temperature=18.0),
                    placement_temperature=24.0, air_temperature=20.0, h_conv=10.0,
                    time_h=24.0)
EXAMPLES = {
    # 1.2 m x 10 m, four wires on a centred cage, read 24 h after the pour
    "tip_intact": _EXAMPLE,
    # the same with a 10 % neck 1 m thick from 4 m
    "tip_neck": dataclasses.replace(_EXAMPLE, name="tip_neck",
                                    anomalies=(Anomaly(4.0, 1.0, -0.10),)),
    # intact, the cage 50 mm off the axis towards 30 deg
    "tip_cage_offset": dataclasses.replace(
        _EXAMPLE, name="tip_cage_offset",
        cage_offset=(round(0.05 * math.cos(math.radians(30.0)), 4),
                     round(0.05 * math.sin(math.radians(30.0)), 4))),
    # eight wires, a one-sided soil inclusion of 8 % of the section at 6 m
    "tip_inclusion": dataclasses.replace(
        _EXAMPLE, name="tip_inclusion", wires=8,
        anomalies=(Anomaly(6.0, 0.8, -0.08, angle=135.0, half_width=60.0),)),
}


# --- the benchmark's catalogue ----------------------------------------------------

# (kind, |area change| range) of the anomalous shafts; "neck" and "bulge" round
# the whole circumference, "inclusion" (soil, one-sided, smaller section) and
# "one_sided_bulge" on one side.
NECK_BINS = ((0.02, 0.03), (0.03, 0.05), (0.05, 0.07), (0.07, 0.10), (0.10, 0.15),
             (0.15, 0.20))
BULGE_BINS = ((0.02, 0.04), (0.04, 0.07), (0.07, 0.12), (0.12, 0.20))
ONE_SIDED_BULGE_BINS = ((0.04, 0.08), (0.08, 0.15))
INTACT = 8  # controls: half with the cage centred, half off-centre
DIAMETER = 1.2  # m: 1.2 m x 10 m mostly
OTHER_DIAMETERS = (0.9, 0.9, 1.5, 1.5)  # m, given to as many shafts drawn at random
LENGTH = 10.0
COVERS = (0.075, 0.125)  # m, concrete outside the cage
OFFSETS = (0.025, 0.075)  # m, an off-centre cage
OFFSET_SHARE = 1 / 3  # of the anomalous shafts, off-centre
THICKNESSES = (0.5, 2.0)  # m
CLEARANCE = 1.5  # m: an anomaly's band from the head and from the toe
HALF_WIDTHS = (45.0, 100.0)  # deg, one-sided; wide enough for local >= -LOCAL_MIN
LOCAL_MIN = 0.5  # a one-sided inclusion removes at most half the local section
TIMES_H = (12.0, 30.0)
# The true mix about the designed one: uniform factors 1 +- these.
MIX_SPREAD = {"binder": 0.05, "H_u": 0.07, "tau": 0.10, "beta": 0.07}


def _uniform(rng, bounds, decimals):
    return round(float(rng.uniform(*bounds)), decimals)


def _design(rng) -> Mix:
    fly_ash = 0.2 if rng.uniform() < 0.3 else 0.0
    return Mix(binder=_uniform(rng, (350.0, 450.0), 0),
               w_cm=_uniform(rng, (0.38, 0.48), 2), fly_ash=fly_ash)


def _true_mix(rng, design: Mix) -> Mix:
    """The mix as poured: binder, H_u, tau and beta off the design's by
    ``MIX_SPREAD`` (uniform)."""
    p = design.parameters()
    f = {k: 1.0 + s * float(rng.uniform(-1.0, 1.0)) for k, s in MIX_SPREAD.items()}
    return dataclasses.replace(design, binder=round(design.binder * f["binder"], 1),
                               H_u=round(p["H_u"] * f["H_u"], -2),
                               tau=round(p["tau"] * f["tau"], 0),
                               beta=round(p["beta"] * f["beta"], 4))


def _cage(rng, diameter: float, off_centre: bool):
    cover = _uniform(rng, COVERS, 3)
    if not off_centre:
        return diameter - 2 * cover, (0.0, 0.0)
    # the wires keep at least 20 mm of concrete outside them
    magnitude = _uniform(rng, (OFFSETS[0], min(OFFSETS[1], cover - 0.02)), 3)
    direction = math.radians(float(rng.uniform(0.0, 360.0)))
    return diameter - 2 * cover, (round(magnitude * math.cos(direction), 4),
                                  round(magnitude * math.sin(direction), 4))


def _anomaly(rng, kind: str, bounds, length: float) -> Anomaly:
    size = _uniform(rng, bounds, 3)
    change = -size if kind in ("neck", "inclusion") else size
    thickness = _uniform(rng, THICKNESSES, 2)
    top = _uniform(rng, (CLEARANCE, length - CLEARANCE - thickness), 2)
    if kind in ("neck", "bulge"):
        return Anomaly(top, thickness, change)
    low = max(HALF_WIDTHS[0], 180.0 * size / LOCAL_MIN)
    return Anomaly(top, thickness, change, angle=_uniform(rng, (0.0, 360.0), 0),
                   half_width=_uniform(rng, (low, HALF_WIDTHS[1]), 0))


def _shaft(rng, anomalies_of, wires: int, off_centre: bool,
           diameter: float) -> TipShaft:
    """A shaft (named later) with ``anomalies_of(length)``'s anomalies."""
    cage_diameter, offset = _cage(rng, diameter, off_centre)
    design = _design(rng)
    soil = Soil(conductivity=_uniform(rng, (1.0, 2.5), 2),
                heat_capacity=_uniform(rng, (1.8e6, 2.6e6), -4),
                temperature=_uniform(rng, (14.0, 24.0), 1))
    time_h = round(float(rng.uniform(*TIMES_H)) * 4) / 4  # the logger's quarter hours
    return TipShaft("", LENGTH, diameter, anomalies=tuple(anomalies_of(LENGTH)),
                    cage_diameter=round(cage_diameter, 3), cage_offset=offset,
                    wires=wires, mix=_true_mix(rng, design), design=design, soil=soil,
                    placement_temperature=_uniform(rng, (18.0, 32.0), 1),
                    air_temperature=_uniform(rng, (10.0, 32.0), 1),
                    h_conv=_uniform(rng, (5.0, 15.0), 1), time_h=time_h)


def catalogue(seed: int = 2026) -> list[TipShaft]:
    """The TIP benchmark's shafts, the same for the same ``seed``, shuffled and
    named ``T01``... so that a name tells nothing:

    - ``INTACT`` (8) controls, 4 and 8 wires alternately, half with the cage
      off-centre by 25-75 mm;
    - a full-circumference neck in each of ``NECK_BINS`` (2-20 % of the area) and a
      one-sided inclusion in each, the wire counts crossed so that every bin has a
      4-wire and an 8-wire shaft; a full bulge in each of ``BULGE_BINS`` and a
      one-sided bulge in each of ``ONE_SIDED_BULGE_BINS``;
    - ``OFFSET_SHARE`` of the anomalous shafts with an off-centre cage.

    Each: 10 m long, 1.2 m across but for ``OTHER_DIAMETERS`` (two of 0.9 m and
    two of 1.5 m, drawn among all), cover
    75-125 mm, bands 0.5-2 m thick at least 1.5 m from the head and the toe,
    one-sided half-widths 45-100 deg (wider where needed so that an inclusion
    removes at most half the local section), the designed mix (binder 350-450
    kg/m^3, w/cm 0.38-0.48, 30 % with 20 % fly ash) and the true one about it
    (``MIX_SPREAD``), soil 1.0-2.5 W/(m K), 1.8-2.6 MJ/(m^3 K) at 14-24 C,
    placement at 18-32 C, air at 10-32 C, read 12-30 h after the pour.
    """
    rng = np.random.default_rng(seed)
    plan = ([("neck", b, (8, 4)[k % 2]) for k, b in enumerate(NECK_BINS)]
            + [("inclusion", b, (4, 8)[k % 2]) for k, b in enumerate(NECK_BINS)]
            + [("bulge", b, (4, 8)[k % 2]) for k, b in enumerate(BULGE_BINS)]
            + [("one_sided_bulge", b, (8, 4)[k % 2])
               for k, b in enumerate(ONE_SIDED_BULGE_BINS)])
    diameters = np.full(INTACT + len(plan), DIAMETER)
    diameters[rng.permutation(diameters.size)[:len(OTHER_DIAMETERS)]] = OTHER_DIAMETERS
    shafts = [_shaft(rng, lambda length: (), (4, 8)[k % 2], k >= INTACT // 2,
                     diameters[k]) for k in range(INTACT)]
    for k, (kind, bounds, wires) in enumerate(plan, INTACT):
        off_centre = bool(rng.uniform() < OFFSET_SHARE)
        shafts.append(_shaft(rng, lambda length, kind=kind, bounds=bounds:
                             (_anomaly(rng, kind, bounds, length),),
                             wires, off_centre, float(diameters[k])))
    order = rng.permutation(len(shafts))
    return [dataclasses.replace(shafts[k], name=f"T{i + 1:02d}")
            for i, k in enumerate(order)]


def prior_for(shaft: TipShaft, seed: int = 0) -> dict:
    """What an engineer would be told about ``shaft``, as values for
    ``inverse.tip.invert``: {"shaft": {"length", "diameter"} (for
    ``inverse.ShaftPrior``), "mix": the designed ``Mix``, "soil": a ``Soil`` of the
    nominal 1.5 W/(m K) and 2.0 MJ/(m^3 K) at the true ground temperature +- 1 C,
    "site": the placement temperature as measured at the truck (+- 1 C), the air
    temperature and h_conv, "cage": {"diameter", "angles"} (for
    ``inverse.tip.Cage``; the offset is not known), "pour_volume": the true
    volume +- 2 % (truck tickets), "time_h": when the wires were read}. The errors
    are uniform (``seed``)."""
    rng = np.random.default_rng(seed)
    off = [float(v) for v in rng.uniform(-1.0, 1.0, 3)]
    return {"shaft": {"length": shaft.length, "diameter": shaft.diameter},
            "mix": shaft.designed_mix,
            "soil": Soil(conductivity=1.5, heat_capacity=2.0e6,
                         temperature=round(shaft.soil.temperature + off[0], 1)),
            "site": {"placement_temperature":
                     round(shaft.placement_temperature + off[1], 1),
                     "air_temperature": shaft.air_temperature,
                     "h_conv": shaft.h_conv},
            "cage": {"diameter": shaft.cage_diameter, "angles": shaft.wire_angles},
            "pour_volume": truth(shaft)["pour_volume"] * (1.0 + 0.02 * off[2]),
            "time_h": shaft.time_h}
