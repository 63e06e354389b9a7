"""Synthetic sonic-echo records, made so that the inversion is judged without
"inverse crime": the records come from a model other than the one that inverts
them, on a finer grid, with noise, several blows averaged.

- ``Shaft``: the truth of one synthetic shaft (geometry, concrete, soil, toe,
  defects, the hammer's pulse width).
- ``blows(shaft, ...)``: one forward run (``dshaft.scenes.pile_1d`` on a 2 cm grid,
  five to ten times finer than an inversion's 0.1-0.2 m segments, or the 3-D
  lattice ``dshaft.scenes.shaft_wave``), resampled from t = 0 at the logger's rate
  and copied into noisy blows; ``record(shaft, ...)`` averages them into a
  ``Record`` (``inverse.records.from_blows``).
- ``write_csv`` / ``write_truth`` / ``read_truth``: a record as ``load_record``
  reads it, the truth in a sidecar ``<name>.truth.json``.
- ``catalogue(seed)``: a fixed, seeded set of 48 shafts for a blind benchmark;
  ``defect_bins`` puts a defect in its ``AREA_BINS`` x ``DEPTH_BINS`` cell.
- ``prior_for(shaft, seed)``: what an engineer would be told about a shaft, as
  keyword arguments for ``inverse.prior.ShaftPrior``.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
from pathlib import Path

import numpy as np

import dshaft
from dshaft import checks
from dshaft.errors import InputError
from dshaft.scenes import piles
from dshaft.scenes.pile_1d import pile_1d
from dshaft.scenes.shaft_wave import shaft_wave
from inverse import records

MODELS = ("1d", "3d")
# The 1-D truth's segment length, m (an inversion uses 0.1-0.2 m).
SEGMENT = 0.02
# The 3-D truth's default lattice spacings per diameter (the 3-D lattice costs
# minutes a shaft at 8-10 on two cores).
SPACINGS_PER_DIAMETER = 8
# A little bond damping quiets the soil lattice's ringing near its cut-off
# (examples/sonic_echo_forward.py) and barely touches a ~1 kHz pulse.
LATTICE_DAMPING = 0.03
POISSON = 0.2  # the concrete's; it plays no part in 1-D
PEAK_FORCE = 1e3  # N
# Blow-to-blow amplitude change: a factor uniform in 1 +- this.
AMPLITUDE_SPREAD = 0.05
# Correlation time of the coloured noise over the pulse width.
CORRELATION_FRACTION = 0.25
# What the engineer is told (``prior_for``).
NOMINAL_SPEED = 4000.0
NOMINAL_SPEED_RANGE = (3500.0, 4500.0)
NOMINAL_DENSITY = 2400.0
SOIL_SPEED_ERROR = 0.25
# Detection-table bins: |area change| (fraction of the nominal section) and the
# defect's depth over the diameter; [low, high).
AREA_BINS = ((0.05, 0.10), (0.10, 0.20), (0.20, 0.45))
DEPTH_BINS = ((0.0, 10.0), (10.0, 20.0), (20.0, math.inf))


@dataclasses.dataclass(frozen=True)
class Shaft:
    """The truth of one synthetic shaft.

    length, diameter: m. wave_speed: the concrete's bar speed, m/s (Young's
    modulus ``density wave_speed^2``, Poisson ratio ``POISSON``). density: kg/m^3.
    soil: ``dshaft.SoilLayer`` tuple, the first from the head (depth 0; default
    one layer of Vs = 200 m/s to 10 m below the toe). toe: "soil", "rock" or
    "free". defects: ``dshaft.Defect`` tuple. pulse_width: the hammer's half-sine,
    s (its peak force is ``PEAK_FORCE``).
    """

    name: str
    length: float
    diameter: float
    wave_speed: float
    density: float = 2400.0
    soil: tuple | None = None
    toe: str = "soil"
    defects: tuple = ()
    pulse_width: float = 0.5e-3

    def __post_init__(self):
        checks.scalars(length=self.length, diameter=self.diameter,
                       wave_speed=self.wave_speed, density=self.density,
                       pulse_width=self.pulse_width)
        for field, unit in (("length", "m"), ("diameter", "m"), ("wave_speed", "m/s"),
                            ("density", "kg/m^3"), ("pulse_width", "s")):
            checks.positive(f"Shaft.{field}", getattr(self, field), unit)
        checks.choice("Shaft.toe", self.toe, piles.TOES)
        soil = self.soil
        if soil is None:
            soil = (dshaft.SoilLayer(0.0, self.length + 10.0, 200.0),)
        soil = piles.soil_layers(soil, self.length)
        if soil and abs(soil[0].top) > 1e-9:
            raise InputError(f"Shaft.soil[0].top={soil[0].top!r} m must be 0 (the "
                             "ground at the head)")
        object.__setattr__(self, "soil", soil)
        object.__setattr__(self, "defects",
                           piles.defect_records(self.defects, self.length))

    @property
    def intact(self) -> bool:
        return not self.defects

    @property
    def concrete(self) -> dshaft.Material:
        return dshaft.Material(self.density * self.wave_speed**2, POISSON, self.density)

    @property
    def hammer(self) -> dshaft.Hammer:
        return dshaft.Hammer(pulse_width=self.pulse_width, peak_force=PEAK_FORCE)

    def as_dict(self) -> dict:
        """The truth as plain JSON values (``Shaft.from_dict`` reads it back)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> Shaft:
        """The ``Shaft`` of ``as_dict``'s values (records as dicts)."""
        values = dict(values)
        values["soil"] = tuple(dshaft.SoilLayer(**s) for s in values.get("soil") or ())
        values["defects"] = tuple(_defect(d) for d in values.get("defects", ()))
        return cls(**values)


def _defect(values: dict) -> dshaft.Defect:
    fill = values.get("material")
    return dshaft.Defect(**{**values, "material": fill and dshaft.Material(**fill)})


# --- forward runs and blows -------------------------------------------------------


def default_duration(shaft: Shaft) -> float:
    """2.5 toe round trips and two pulse widths, s."""
    return 2.5 * 2.0 * shaft.length / shaft.wave_speed + 2.0 * shaft.pulse_width


def _resolution(shaft: Shaft, model: str, resolution) -> float:
    """The truth's grid step, m: the 1-D segment or the 3-D lattice spacing."""
    if resolution is None:
        return SEGMENT if model == "1d" else shaft.diameter / SPACINGS_PER_DIAMETER
    checks.positive("resolution", resolution, "m")
    return float(resolution)


def scene(shaft: Shaft, model: str = "1d", resolution: float | None = None,
          sensor_radius: float | None = None) -> dshaft.Scene:
    """The truth's forward scene: ``pile_1d`` with segments of ``resolution``
    (default ``SEGMENT``), or ``shaft_wave`` at lattice spacing ``resolution``
    (default D / ``SPACINGS_PER_DIAMETER``), the hammer at the centre and one
    sensor ``sensor_radius`` from it (default D / 4)."""
    checks.choice("model", model, MODELS)
    step = _resolution(shaft, model, resolution)
    common = {"length": shaft.length, "diameter": shaft.diameter,
              "concrete": shaft.concrete, "soil": list(shaft.soil),
              "defects": list(shaft.defects), "toe": shaft.toe, "hammer": shaft.hammer}
    if model == "1d":
        return pile_1d(n_segments=max(2, math.ceil(shaft.length / step - 1e-9)),
                       **common)
    radius = 0.25 * shaft.diameter if sensor_radius is None else sensor_radius
    return shaft_wave(spacing=step, sensors=[(float(radius), 0.0)],
                      damping=LATTICE_DAMPING, **common)


@functools.lru_cache(maxsize=16)
def _clean(shaft, model, resolution, sampling_rate, duration, sensor_radius):
    """(times, head velocity positive down, force, sensor radius) of one run,
    resampled at ``sampling_rate`` from t = 0 (read-only arrays)."""
    sc = scene(shaft, model, resolution, sensor_radius)
    result = dshaft.run(sc, duration=duration, sample_every=1, energy=False)
    t_run = np.asarray(result.times, np.float64)
    v_run = -np.asarray(result.receivers["velocity"], np.float64)[:, 0, 2]
    f_run = np.asarray(result.receivers["force"], np.float64)
    times = np.arange(math.floor(duration * sampling_rate + 1e-9) + 1) / sampling_rate
    radius = None
    if model == "3d":
        node = sc.config.model.sensor_nodes[0]
        radius = float(np.hypot(sc.config.model.x[node], sc.config.model.y[node]))
    out = (times, np.interp(times, t_run, v_run), np.interp(times, t_run, f_run))
    for a in out:
        a.setflags(write=False)
    return (*out, radius)


def _noise(rng, shape, colour: float, phi: float) -> np.ndarray:
    """Unit-variance noise: white, plus an AR(1) process of lag-one correlation
    ``phi`` carrying ``colour`` of the variance (started stationary)."""
    white = rng.standard_normal(shape)
    innovation = rng.standard_normal(shape)
    red = np.empty(shape)
    red[0] = innovation[0]
    gain = math.sqrt(1.0 - phi**2)
    for i in range(1, shape[0]):
        red[i] = phi * red[i - 1] + gain * innovation[i]
    return math.sqrt(1.0 - colour) * white + math.sqrt(colour) * red


def blows(shaft: Shaft, n_blows: int = 4, noise: float = 0.02, colour: float = 0.5,
          model: str = "1d", resolution: float | None = None,
          sampling_rate: float = 50e3, duration: float | None = None, seed: int = 0,
          sensor_radius: float | None = None):
    """``n_blows`` noisy blows on ``shaft``'s head from ONE forward run.

    The run: ``scene(shaft, model, resolution, sensor_radius)`` (1-D: ``pile_1d``
    on ``SEGMENT`` = 2 cm segments, ``sensor_radius`` unused; 3-D: ``shaft_wave`` at
    spacing D / 8, the hammer at the centre, the sensor D / 4 from it, a bond
    damping ratio ``LATTICE_DAMPING``), every step recorded, linearly
    resampled at ``sampling_rate`` (Hz) from t = 0 to ``duration`` (s; default
    ``default_duration``: 2.5 x 2L/c + 2 pulse widths). Runs are cached, so blows
    of the same shaft at other noise levels or seeds do not run it again.

    Each blow ``b`` is ``a_b v(t) + noise peak|v| n_b(t)``: ``a_b`` uniform in
    ``1 +- AMPLITUDE_SPREAD`` (the hammer's force changes from blow to blow; its
    pulse width does not), and ``n_b`` independent unit-variance noise, a share
    ``colour`` of its variance an AR(1) process of correlation time
    ``CORRELATION_FRACTION`` x the pulse width, the rest white. The amplitudes are
    drawn first, so ``noise=0`` with the same ``seed`` gives the noiseless blows.

    Returns (times (n,) s, velocity (n, n_blows) m/s positive down, force (n,) N:
    the hammer's half-sine at the blows' mean amplitude).
    """
    return _blows(shaft, n_blows, noise, colour, model, resolution, sampling_rate,
                  duration, seed, sensor_radius)[:3]


def _blows(shaft, n_blows, noise, colour, model, resolution, sampling_rate, duration,
           seed, sensor_radius):
    """``blows`` and the radius of the node that recorded them (3-D; else None)."""
    if isinstance(n_blows, bool) or int(n_blows) != n_blows or n_blows < 1:
        raise InputError(f"n_blows={n_blows!r} must be a whole number >= 1")
    checks.non_negative("noise", noise, "(fraction of the record's peak)")
    checks.in_range("colour", colour, 0.0, 1.0)
    checks.positive("sampling_rate", sampling_rate, "Hz")
    if duration is not None:
        checks.positive("duration", duration, "s")
    checks.choice("model", model, MODELS)
    duration = default_duration(shaft) if duration is None else float(duration)
    sensor_radius = None if model == "1d" else sensor_radius
    times, clean, force, radius = _clean(
        shaft, model, _resolution(shaft, model, resolution), float(sampling_rate),
        duration, sensor_radius)
    rng = np.random.default_rng(seed)
    amplitude = 1.0 + AMPLITUDE_SPREAD * rng.uniform(-1.0, 1.0, int(n_blows))
    phi = math.exp(-1.0 / (sampling_rate * CORRELATION_FRACTION * shaft.pulse_width))
    scatter = _noise(rng, (times.size, int(n_blows)), float(colour), phi)
    velocity = clean[:, None] * amplitude + noise * np.abs(clean).max() * scatter
    return times.copy(), velocity, force * amplitude.mean(), radius


def record(shaft: Shaft, n_blows: int = 4, noise: float = 0.02, colour: float = 0.5,
           model: str = "1d", resolution: float | None = None,
           sampling_rate: float = 50e3, duration: float | None = None, seed: int = 0,
           sensor_radius: float | None = None) -> records.Record:
    """``blows(shaft, ...)`` (the same arguments) averaged by
    ``inverse.records.from_blows``; 3-D records carry the radius of the head node
    that recorded them."""
    times, velocity, force, radius = _blows(
        shaft, n_blows, noise, colour, model, resolution, sampling_rate, duration,
        seed, sensor_radius)
    what = "dz" if model == "1d" else "spacing"
    step = _resolution(shaft, model, resolution)
    return records.from_blows(times, velocity, force=force, sensor_radius=radius,
                              source=f"synthetic: {shaft.name} ({model}, "
                                     f"{what}={step:.3g} m)")


# --- files ----------------------------------------------------------------------


def write_csv(path, times, v_blows, force=None, comment: str = "",
              sensor_radius: float | None = None) -> Path:
    """A record as ``inverse.load_record`` reads it: ``#`` lines of ``comment``
    first (provenance only: the truth goes to ``write_truth``'s sidecar) and of
    ``sensor_radius`` (m) when given, then the header
    ``time_s,velocity_m_s_1,...,velocity_m_s_k[,force_N]`` and one row a sample.
    times (n,) s; v_blows (n,) or (n, k) m/s; force (n,) N or None."""
    times = np.asarray(times, np.float64).reshape(-1)
    velocity = np.asarray(v_blows, np.float64)
    velocity = velocity[:, None] if velocity.ndim == 1 else velocity
    if velocity.ndim != 2 or velocity.shape[0] != times.size:
        raise InputError(f"v_blows has shape {velocity.shape}; it must be "
                         f"(n_samples={times.size}, n_blows)")
    columns = [times[:, None], velocity]
    names = ["time_s"] + [f"velocity_m_s_{k + 1}" for k in range(velocity.shape[1])]
    formats = ["%.8g"] + ["%.6e"] * velocity.shape[1]
    if force is not None:
        force = np.asarray(force, np.float64).reshape(-1)
        if force.size != times.size:
            raise InputError(f"force has {force.size} samples; the times have "
                             f"{times.size}")
        columns.append(force[:, None])
        names.append("force_N")
        formats.append("%.6e")
    path = Path(path)
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    if sensor_radius is not None:
        checks.non_negative("sensor_radius", sensor_radius, "m")
        lines.append(f"# sensor_radius_m: {float(sensor_radius):.6g}")
    with path.open("w") as f:
        f.write("".join(line + "\n" for line in lines) + ",".join(names) + "\n")
        np.savetxt(f, np.hstack(columns), fmt=formats, delimiter=",")
    return path


def truth_path(path) -> Path:
    """The truth's sidecar of a record file: ``<name>.truth.json`` beside it."""
    path = Path(path)
    return path.with_name(path.name.split(".")[0] + ".truth.json")


def write_truth(path, shaft: Shaft, **provenance) -> Path:
    """Write ``shaft``'s truth (and how its record was made: ``provenance``, JSON
    values) to the sidecar of the record at ``path``; returns the sidecar's path."""
    out = truth_path(path)
    out.write_text(json.dumps({"shaft": shaft.as_dict(), "made_by": provenance},
                              indent=1) + "\n")
    return out


def read_truth(path) -> tuple[Shaft, dict]:
    """(the ``Shaft``, the provenance) from a record's sidecar (or the sidecar)."""
    path = Path(path)
    values = json.loads((path if path.name.endswith(".truth.json")
                         else truth_path(path)).read_text())
    return Shaft.from_dict(values["shaft"]), values.get("made_by", {})


# --- the benchmark's catalogue ----------------------------------------------------

DIAMETERS = (0.45, 0.6, 0.75, 0.9, 1.05, 1.2, 1.5)  # m, the usual augers
DIAMETER_WEIGHTS = (1, 2, 2, 2, 1, 1, 1)  # the middle sizes are the common ones
SLENDERNESS = (10.0, 30.0)  # L / D
LENGTHS = (6.0, 30.0)  # m
SPEEDS = (3600.0, 4400.0)  # m/s
PULSE_WIDTHS = (0.4e-3, 1.0e-3)  # s, raised to 4 D / c where that is longer
PULSE_PER_DIAMETER = 4.0  # c T / D at least: 1-D theory stays fair
SOIL_SPEEDS = (120.0, 400.0)  # m/s
THICKNESSES = (0.2, 2.0)  # m
SOFT_TOE_THICKNESSES = (0.2, 1.0)  # m
CLEARANCE = 1.0  # m: below the head, between defects, above the toe
# Single defects: (kind, area bin, depth bin), covering every cell for necks.
SINGLES = ([("neck", a, z) for z in range(3) for a in range(3)]
           + [("neck", 0, 2), ("neck", 1, 1), ("neck", 2, 0)]
           + [("inclusion", a, z) for a, z in ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2),
                                               (2, 0))]
           + [("bulge", a, z) for a, z in ((0, 2), (1, 0), (2, 1), (0, 0), (1, 1),
                                           (2, 2))]
           + [("soft_toe", a, z) for a, z in ((0, 1), (1, 2), (2, 1), (0, 2), (1, 1),
                                              (2, 2))])
PAIRS = (("neck", "bulge"), ("neck", "bulge"), ("neck", "neck"), ("bulge", "neck"),
         ("neck", "inclusion"), ("inclusion", "bulge"), ("neck", "soft_toe"),
         ("bulge", "soft_toe"))
INTACT = 10


def defect_bins(defect: dshaft.Defect, diameter: float) -> tuple[int, int]:
    """(area bin, depth bin): indices into ``AREA_BINS`` (by ``|1 - area_ratio|``)
    and ``DEPTH_BINS`` (by mid-depth / diameter); -1 outside every bin."""
    change = abs(1.0 - defect.area_ratio)
    depth = (defect.top + 0.5 * defect.thickness) / diameter
    return (next((k for k, (lo, hi) in enumerate(AREA_BINS) if lo <= change < hi), -1),
            next((k for k, (lo, hi) in enumerate(DEPTH_BINS) if lo <= depth < hi), -1))


def _uniform(rng, bounds, decimals):
    return round(float(rng.uniform(*bounds)), decimals)


def _geometry(rng, slenderness):
    """(L, D) with L / D in ``slenderness`` and ``SLENDERNESS``, L in ``LENGTHS``."""
    lo, hi = max(slenderness[0], SLENDERNESS[0]), min(slenderness[1], SLENDERNESS[1])
    while True:
        diameter = float(rng.choice(DIAMETERS, p=np.divide(DIAMETER_WEIGHTS,
                                                           sum(DIAMETER_WEIGHTS))))
        length = round(rng.uniform(lo, hi) * diameter, 1)
        if LENGTHS[0] <= length <= LENGTHS[1] and lo <= length / diameter <= hi:
            return length, diameter


def _band(rng, kind, area_bin, thickness, top_range):
    """One defect of ``kind`` with its area change in ``AREA_BINS[area_bin]``, its
    top drawn in ``top_range`` (m)."""
    lo, hi = AREA_BINS[area_bin]
    change = round(rng.uniform(lo + 0.005, hi - 0.005), 3)
    ratio = round(1.0 + change if kind == "bulge" else 1.0 - change, 3)
    angle = round(rng.uniform(0.0, 360.0)) if kind == "inclusion" else None
    top = round(rng.uniform(*top_range), 2)
    return dshaft.Defect(kind, top, thickness, ratio, angle=angle)


def _thickness(rng, kind):
    return _uniform(rng, SOFT_TOE_THICKNESSES if kind == "soft_toe" else THICKNESSES, 2)


def _soft_toe(rng, area_bin, thickness, length):
    """A soft toe of ``thickness`` reaching the toe at ``length``."""
    top = round(length - thickness, 2)
    return _band(rng, "soft_toe", area_bin, round(length - top, 2), (top, top))


def _single(rng, kind, area_bin, depth_bin):
    """(L, D, the defect) with the defect's whole band in its depth bin."""
    thickness = _thickness(rng, kind)
    z_lo, z_hi = DEPTH_BINS[depth_bin]
    while True:
        if kind == "soft_toe":  # its depth is the shaft's length
            length, diameter = _geometry(rng, (z_lo + 0.5, z_hi - 0.5))
            if length - thickness > z_lo * diameter:
                return length, diameter, _soft_toe(rng, area_bin, thickness, length)
            continue
        length, diameter = _geometry(rng, (z_lo + 1.0, SLENDERNESS[1]))
        top_lo = max(CLEARANCE, z_lo * diameter) + 0.01
        top_hi = min(z_hi * diameter, length - CLEARANCE) - thickness - 0.01
        if top_hi > top_lo:
            return length, diameter, _band(rng, kind, area_bin, thickness,
                                           (top_lo, top_hi))


def _pair(rng, kinds, bins):
    """(L, D, two defects top to bottom, ``CLEARANCE`` apart, their area changes
    in ``AREA_BINS[bins[0]]`` and ``AREA_BINS[bins[1]]``)."""
    toe = kinds[1] == "soft_toe"
    while True:
        length, diameter = _geometry(rng, (15.0, SLENDERNESS[1]))
        t = [_thickness(rng, k) for k in kinds]
        # the lowest top the second defect may have
        bottom = length - t[1] if toe else length - CLEARANCE - t[1]
        if bottom - t[0] - 2 * CLEARANCE < 0.1:
            continue
        first = _band(rng, kinds[0], bins[0], t[0],
                      (CLEARANCE, bottom - CLEARANCE - t[0] - 0.02))
        low = first.top + t[0] + CLEARANCE + 0.01
        second = (_soft_toe(rng, bins[1], t[1], length) if toe else
                  _band(rng, kinds[1], bins[1], t[1], (low, bottom - 0.01)))
        return length, diameter, (first, second)


def _soil(rng, length):
    """1-3 layers from the head to 10 m below the toe, Vs in ``SOIL_SPEEDS``."""
    n = int(rng.integers(1, 4))
    cuts = sorted(round(float(z), 1) for z in rng.uniform(1.0, length - 1.0, n - 1))
    edges = [0.0, *cuts, length + 10.0]
    return tuple(dshaft.SoilLayer(top, bottom, _uniform(rng, SOIL_SPEEDS, 0),
                                  _uniform(rng, (1700.0, 2000.0), -1),
                                  _uniform(rng, (0.3, 0.4), 2))
                 for top, bottom in itertools.pairwise(edges) if bottom > top)


def _shaft(rng, length, diameter, defects):
    """A ``Shaft`` (named later) around a geometry and its defects."""
    speed = _uniform(rng, SPEEDS, -1)
    width = max(_uniform(rng, PULSE_WIDTHS, 5),
                round(math.ceil(PULSE_PER_DIAMETER * diameter / speed * 1e5) * 1e-5, 5))
    toe = "rock" if rng.uniform() < 0.35 else "soil"
    return Shaft("", length, diameter, speed, soil=_soil(rng, length), toe=toe,
                 defects=tuple(defects), pulse_width=width)


def catalogue(seed: int = 2026) -> list[Shaft]:
    """The blind benchmark's shafts, the same for the same ``seed``: ``INTACT``
    (10) intact controls, the ``SINGLES`` (12 necks, 6 inclusions, 6 bulges, 6
    soft toes, each cell of ``AREA_BINS`` x ``DEPTH_BINS`` covered, the band
    wholly inside its depth bin) and the ``PAIRS`` (8 two-defect shafts), shuffled
    and named ``S01``... so that a name tells nothing.

    L / D 10-30 (L 6-30 m, D from ``DIAMETERS``), bar speed 3600-4400 m/s, pulse
    width 0.4-1.0 ms raised to ``4 D / c`` where that is longer (up to 1.7 ms at
    D = 1.5 m), 1-3 soil layers of Vs 120-400 m/s, toes on soil or (35 %) rock;
    defects 0.2-2 m thick (soft toes 0.2-1 m), 5-45 % area change, tops at least
    1 m down and 1 m apart, and 1 m above the toe except soft toes.
    """
    rng = np.random.default_rng(seed)
    shafts = [_shaft(rng, *_geometry(rng, SLENDERNESS), ()) for _ in range(INTACT)]
    for kind, area_bin, depth_bin in SINGLES:
        length, diameter, defect = _single(rng, kind, area_bin, depth_bin)
        shafts.append(_shaft(rng, length, diameter, (defect,)))
    for k, kinds in enumerate(PAIRS):
        length, diameter, defects = _pair(rng, kinds, (k % 3, (k + 1) % 3))
        shafts.append(_shaft(rng, length, diameter, defects))
    order = rng.permutation(len(shafts))
    return [dataclasses.replace(shafts[k], name=f"S{i + 1:02d}")
            for i, k in enumerate(order)]


def prior_for(shaft: Shaft, seed: int = 0) -> dict:
    """Keyword arguments for ``inverse.prior.ShaftPrior``: what an engineer would
    be told. The as-built length and the diameter (the truth's), the nominal bar
    speed ``NOMINAL_SPEED`` within ``NOMINAL_SPEED_RANGE`` (the truth must lie in
    it), the nominal density, the truth's soil layers with each Vs off by a factor
    uniform in ``1 +- SOIL_SPEED_ERROR`` (``seed``), and the truth's toe."""
    lo, hi = NOMINAL_SPEED_RANGE
    if not lo <= shaft.wave_speed <= hi:
        raise InputError(f"shaft {shaft.name!r}: wave_speed={shaft.wave_speed} m/s "
                         f"lies outside the prior's range {NOMINAL_SPEED_RANGE} m/s")
    rng = np.random.default_rng(seed)
    factors = 1.0 + SOIL_SPEED_ERROR * rng.uniform(-1.0, 1.0, len(shaft.soil))
    speeds = [round(s.shear_wave_speed * f, 1) for s, f in zip(shaft.soil, factors)]
    soil = tuple(dataclasses.replace(layer, shear_wave_speed=v)
                 for layer, v in zip(shaft.soil, speeds))
    return {"length": shaft.length, "diameter": shaft.diameter,
            "wave_speed": NOMINAL_SPEED, "wave_speed_range": NOMINAL_SPEED_RANGE,
            "soil": soil, "toe": shaft.toe, "density": NOMINAL_DENSITY}
