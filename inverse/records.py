"""Wave records for the inversion: ``Record``, the loaders and the checks.

A ``Record`` holds what one pulse-echo (sonic-echo) or impulse-response test
measured at the shaft's head: uniform sample times, the head velocity of one or
more sensors, the hammer force when it was measured, and a noise level. Velocity
is positive *into* the shaft (down), the convention of PIT plots, so the first
arrival is a positive pulse.

Building one. ``from_blows`` averages several blows of one sensor (assumed
triggered alike: trigger jitter counts as noise); ``from_sensors`` keeps several
sensors of one blow apart; ``load_record`` reads a CSV or a dshaft result file
into one of them. Each orients the sign (the helper ``_orientation``): the *first
pulse* is the largest ``|v|`` sample in the same-signed run around the first
sample above ``ARRIVAL_FRACTION`` of the largest ``|v|``; a negative one flips the
column (several blows: the mean; several sensors: each column), and ``source``
says so. A measured force is flipped likewise so the hammer force is positive.

Noise (the helper ``_noise``), the standard deviation of the noise on the
*averaged* column:

- several blows: the sample spread of the blows about their mean, pooled over
  time (``n (n_blows - 1)`` degrees of freedom), over ``sqrt(n_blows)``;
- one blow with at least ``PRETRIGGER_MIN`` samples before the first arrival
  (those before ``|v|`` first exceeds ``ONSET_FRACTION`` of its largest value,
  less ``PRETRIGGER_MARGIN``): their standard deviation;
- otherwise the MAD of the second differences, ``1.4826 MAD / sqrt(6)`` (white
  noise of std s has second differences of std ``sqrt(6) s``). The median ignores
  the pulse where it is short against the record and the MAD about the median
  ignores a steady curvature, but a smooth signal still biases it upwards: on a
  noiseless half-sine of amplitude A and width T filling the record it reads
  ``0.15 A (pi dt / T)^2``, 0.2 % of A at 25 samples per pulse.

Either way the noise is never below the rounding noise of a 16-bit digitiser
spanning the peak (``DIGITISER_NOISE``), so a noiseless synthetic record gets a
small positive level. A column whose largest ``|v|`` is not above ``PULSE_SNR``
times its noise has no pulse (flat, or pure noise) and raises.

Files (``load_record``). A CSV has a header row naming each column's quantity
and unit, ``time_s|time_ms|time_us``, ``velocity_m_s|velocity_mm_s``,
``acceleration_m_s2|acceleration_g`` and ``force_N|force_kN``, velocity and
acceleration numbered ``_1, _2, ...`` for several channels; a bare ``time``,
``velocity``... takes its unit from the caller's ``time_unit=`` etc. (a header
unit that disagrees with the caller's raises). Lines starting with ``#`` are
comments; ``# sensor_radius_m: 0.3`` (or ``0.3, 0.5``) sets the radii. An
acceleration is integrated by the cumulative trapezoid from zero velocity; its
drift is removed by subtracting its pre-trigger mean (a sensor offset) when there
are ``PRETRIGGER_MIN`` pre-trigger samples, or else by subtracting the line
through the origin, ``b (t - t0)``, fitted to the integrated velocity by least
squares (the head is at rest at the trigger; this also removes any true trend of
the head velocity, so a record with a pre-trigger is better). A dshaft result
file (``dshaft.Result.save``) gives ``-v_z`` of each velocity receiver (z is up,
the hammer pushes -z) as one sensor each, and ``/receivers/force`` when it is
one (n,) series.

First arrival (``first_arrival``), on the first column: ``peak`` and
``peak_time`` at the first pulse's peak sample; ``onset`` where the pulse first
rises through ``ONSET_FRACTION`` of its peak (linear between samples); ``width``
the pulse's duration above ``level = WIDTH_FRACTION`` of its peak (at least three
noise levels, at most half the peak), converted to the half-sine of the same
duration above that level: ``duration / (1 - 2 asin(level / peak) / pi)``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from dshaft.errors import InputError
from dshaft.io import load as load_result

STANDARD_GRAVITY = 9.80665  # m/s^2 per g
# Factors to SI, keyed by the unit's normalised name (lower case, "/" as "_", no "^").
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "velocity": {"m_s": 1.0, "mm_s": 1e-3},
    "acceleration": {"m_s2": 1.0, "g": STANDARD_GRAVITY},
    "force": {"n": 1.0, "kn": 1e3},
}
HEADER_NAMES = ("time_s|time_ms|time_us, velocity_m_s|velocity_mm_s, "
                "acceleration_m_s2|acceleration_g, force_N|force_kN")
MIN_SAMPLES = 16
UNIFORM_TOLERANCE = 0.01  # largest relative departure of a step from the median step
PRETRIGGER_MIN = 20
PRETRIGGER_MARGIN = 2  # samples left out just before the first arrival's rise
ARRIVAL_FRACTION = 0.5  # the first arrival is the first sample above this of max |v|
ONSET_FRACTION = 0.1
WIDTH_FRACTION = 0.05
PULSE_SNR = 5.0
MIN_SAMPLES_PER_PULSE = 8
MAD_TO_STD = 1.4826  # the MAD of a normal variable is 1 / 1.4826 of its std
DIGITISER_NOISE = 2.0**-15 / math.sqrt(12.0)  # 16-bit rounding, per unit of peak
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


@dataclasses.dataclass(frozen=True, eq=False)
class Record:
    """One head record of one shaft.

    times: (n,) s, uniformly spaced and increasing.
    velocity: (n, n_sensors) m/s, positive down (into the shaft); several blows of
      one sensor are already averaged into one column.
    force: (n,) N, the hammer force (impulse-response tests), or None.
    noise: (n_sensors,) m/s, the standard deviation of the noise on each averaged
      column (from the spread of the blows, or estimated from one blow).
    blows: how many blows were averaged.
    sensor_radius: (n_sensors,) m, each sensor's distance from the hammer (None:
      not known; the 1-D model cannot use it).
    source: where the record came from (a path, or "synthetic: ...").
    """

    times: np.ndarray
    velocity: np.ndarray
    force: np.ndarray | None = None
    noise: np.ndarray | None = None
    blows: int = 1
    sensor_radius: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        times = np.asarray(self.times, np.float64).reshape(-1)
        velocity = np.asarray(self.velocity, np.float64)
        if velocity.ndim == 1:
            velocity = velocity[:, None]
        if velocity.ndim != 2 or velocity.shape[0] != times.size:
            raise InputError(f"Record.velocity has shape {velocity.shape}; it must be "
                             f"(n_samples={times.size}, n_sensors)")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "velocity", velocity)
        if self.force is not None:
            force = np.asarray(self.force, np.float64).reshape(-1)
            if force.size != times.size:
                raise InputError(f"Record.force has {force.size} samples; the times "
                                 f"have {times.size}")
            object.__setattr__(self, "force", force)
        if self.noise is not None:
            noise = np.broadcast_to(np.asarray(self.noise, np.float64),
                                    (velocity.shape[1],)).copy()
            object.__setattr__(self, "noise", noise)
        if self.sensor_radius is not None:
            radius = np.broadcast_to(np.asarray(self.sensor_radius, np.float64),
                                     (velocity.shape[1],)).copy()
            object.__setattr__(self, "sensor_radius", radius)

    @property
    def n_sensors(self) -> int:
        return self.velocity.shape[1]

    @property
    def dt(self) -> float:
        """The sampling interval, s."""
        return float(self.times[1] - self.times[0])

    @property
    def sampling_rate(self) -> float:
        """Samples per second, Hz."""
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])


def from_blows(times, blows, force=None, sensor_radius=None, source: str = "") -> Record:
    """One sensor over several blows, averaged into one column.

    times: (n,) s. blows: (n, n_blows) or (n,) m/s, positive down. force: (n,) N or
    None. The noise is that of the mean (module docstring); a negative first pulse
    flips the record.
    """
    blows = _as_columns(blows)
    _check_samples(times, {"times": times, "blows": blows, "force": force}, _sample)
    mean = blows.mean(axis=1)
    n_blows = blows.shape[1]
    label = f"the mean of {n_blows} blows" if n_blows > 1 else "the blow"
    return _record(times, mean[:, None], [_noise(blows)], [label], force,
                   sensor_radius, source, n_blows)


def from_sensors(times, velocity, force=None, sensor_radius=None,
                 source: str = "") -> Record:
    """Several sensors of one blow, each its own column.

    times: (n,) s. velocity: (n, n_sensors) or (n,) m/s, positive down. Each column
    is oriented and gets its noise by the one-blow estimator separately.
    """
    velocity = _as_columns(velocity)
    _check_samples(times, {"times": times, "velocity": velocity, "force": force},
                   _sample)
    columns = velocity.T[:, :, None]
    noise = [_noise(column) for column in columns]
    labels = [f"sensor {k + 1}" for k in range(velocity.shape[1])]
    return _record(times, velocity, noise, labels, force, sensor_radius, source, 1)


def load_record(path, columns: str = "blows", time_unit: str | None = None,
                velocity_unit: str | None = None, force_unit: str | None = None,
                sensor_radius=None, acceleration_unit: str | None = None) -> Record:
    """Read a CSV or a dshaft result file (formats in the module docstring).

    columns: "blows" (numbered velocity columns are blows of one sensor, averaged)
    or "sensors" (each its own column; always so for a result file). The units
    name a bare header's unit ("s", "ms", "us"; "m/s", "mm/s"; "m/s^2", "g"; "N",
    "kN"). sensor_radius: m, overrides the file's.
    """
    if columns not in ("blows", "sensors"):
        raise InputError(f"columns={columns!r} must be 'blows' or 'sensors'")
    path = Path(path)
    if not path.is_file():
        raise InputError(f"record file {str(path)!r} does not exist (or is not a "
                         "file): check the path")
    try:
        with path.open("rb") as f:
            signature = f.read(len(_HDF5_SIGNATURE))
    except OSError as exc:
        raise InputError(f"record file {str(path)!r} cannot be read ({exc})") from None
    if signature == _HDF5_SIGNATURE:
        return _load_result(path, sensor_radius)
    caller = {"time": time_unit, "velocity": velocity_unit,
              "acceleration": acceleration_unit, "force": force_unit}
    return _load_csv(path, columns, caller, sensor_radius)


def check_record(record: Record, duration_needed: float,
                 pulse_width: float | None = None) -> dict:
    """Raise InputError where the record cannot show what the inversion needs.

    duration_needed: s, the toe echo time 2 L / c of the longest plausible shaft.
    pulse_width: s, the hammer's (None: ``first_arrival``'s estimate). Returns
    ``first_arrival(record)``; a record with no pulse raises.
    """
    arrival = first_arrival(record)
    if record.duration < duration_needed:
        raise InputError(
            f"the record lasts {record.duration * 1e3:.3g} ms; the toe echo of the "
            f"longest plausible shaft (2 L/c = {duration_needed * 1e3:.3g} ms) needs "
            f"{duration_needed * 1e3:.3g} ms: record longer or narrow the length range")
    width = arrival["width"] if pulse_width is None else float(pulse_width)
    if width * record.sampling_rate < MIN_SAMPLES_PER_PULSE:
        raise InputError(
            f"the record is sampled at {record.sampling_rate / 1e3:.4g} kHz, "
            f"{width * record.sampling_rate:.3g} samples per pulse width "
            f"{width * 1e3:.3g} ms; at least {MIN_SAMPLES_PER_PULSE} are needed, a "
            f"rate of {MIN_SAMPLES_PER_PULSE / width / 1e3:.4g} kHz: record at a "
            "higher rate or with a softer hammer tip")
    return arrival


def first_arrival(record: Record) -> dict:
    """The first pulse on the first column (definitions in the module docstring).

    Returns ``dict(onset=s, peak_time=s, width=s, peak=m/s)``; a column with no
    pulse raises InputError.
    """
    v = record.velocity[:, 0]
    times = record.times
    noise = _noise(v[:, None]) if record.noise is None else float(record.noise[0])
    _require_pulse(v, noise, "the first column", record.source)
    k = _first_peak(v)
    y = v * np.sign(v[k])
    peak = y[k]
    lo, _ = _run(y > ONSET_FRACTION * peak, k)
    onset = _crossing(times, y, ONSET_FRACTION * peak, lo, lo - 1)
    level = min(max(WIDTH_FRACTION * peak, 3.0 * noise), 0.5 * peak)
    lo, hi = _run(y > level, k)
    duration = (_crossing(times, y, level, hi, hi + 1)
                - _crossing(times, y, level, lo, lo - 1))
    width = duration / (1.0 - 2.0 * math.asin(level / peak) / math.pi)
    return {"onset": float(onset), "peak_time": float(times[k]),
            "width": float(width), "peak": float(v[k])}


# -- building a record ---------------------------------------------------------


def _as_columns(x) -> np.ndarray:
    x = np.asarray(x, np.float64)
    return x[:, None] if x.ndim == 1 else x


def _record(times, velocity, noise, labels, force, sensor_radius, source, blows):
    """Check each column has a pulse, orient the columns and the force, build."""
    for column, sigma, label in zip(velocity.T, noise, labels):
        _require_pulse(column, sigma, label, source)
    signs = np.array([_orientation(column) for column in velocity.T])
    flipped = [k + 1 for k in np.flatnonzero(signs < 0)]
    if flipped and velocity.shape[1] == 1:
        source += " (sign flipped: first arrival positive)"
    elif flipped:
        source += (f" (sign flipped on sensors {', '.join(map(str, flipped))}: first "
                   "arrival positive)")
    if force is not None and _orientation(np.asarray(force, np.float64)) < 0:
        force = -np.asarray(force, np.float64)
        source += " (force sign flipped: hammer force positive)"
    if sensor_radius is not None and np.size(sensor_radius) not in (1, len(signs)):
        raise InputError(f"sensor_radius has {np.size(sensor_radius)} values; the "
                         f"record has {len(signs)} sensors: give one or one each")
    return Record(times=times, velocity=velocity * signs, force=force, noise=noise,
                  blows=blows, sensor_radius=sensor_radius, source=source)


def _noise(columns: np.ndarray) -> float:
    """The noise std on the mean of ``columns`` (n, n_blows), m/s (module docstring)."""
    n, n_blows = columns.shape
    if n_blows > 1:
        spread = columns - columns.mean(axis=1, keepdims=True)
        estimate = math.sqrt((spread**2).sum() / (n * (n_blows - 1)) / n_blows)
    else:
        x = columns[:, 0]
        lead = _pretrigger(x)
        if lead >= PRETRIGGER_MIN:
            estimate = float(np.std(x[:lead], ddof=1))
        else:
            d2 = np.diff(x, 2)
            mad = float(np.median(np.abs(d2 - np.median(d2))))
            estimate = MAD_TO_STD * mad / math.sqrt(6.0)
    peak = float(np.abs(columns.mean(axis=1)).max())
    return max(estimate, DIGITISER_NOISE * peak)


def _pretrigger(x: np.ndarray) -> int:
    """How many samples come before the first arrival's rise."""
    a = np.abs(x)
    rise = int(np.argmax(a > ONSET_FRACTION * a.max()))
    return max(rise - PRETRIGGER_MARGIN, 0)


def _first_peak(x: np.ndarray) -> int:
    """The index of the first pulse's peak (module docstring)."""
    a = np.abs(x)
    first = int(np.argmax(a >= ARRIVAL_FRACTION * a.max()))
    lo, hi = _run(np.sign(x) == np.sign(x[first]), first)
    return lo + int(np.argmax(a[lo:hi + 1]))


def _orientation(x: np.ndarray) -> float:
    """-1 where the first pulse is negative, else +1."""
    return -1.0 if x[_first_peak(x)] < 0 else 1.0


def _run(mask: np.ndarray, i: int) -> tuple[int, int]:
    """First and last index of the run of True in ``mask`` that holds ``i``."""
    before = np.flatnonzero(~mask[:i])
    after = np.flatnonzero(~mask[i:])
    lo = int(before[-1]) + 1 if before.size else 0
    hi = i + int(after[0]) - 1 if after.size else mask.size - 1
    return lo, hi


def _crossing(times, y, level, inside, outside) -> float:
    """When ``y`` passes ``level`` between samples ``inside`` (above) and
    ``outside`` (below), linearly; the record's end where ``outside`` is off it."""
    if not 0 <= outside < y.size:
        return float(times[inside])
    frac = (level - y[outside]) / (y[inside] - y[outside])
    return float(times[outside] + frac * (times[inside] - times[outside]))


def _require_pulse(x, noise, label, source):
    peak = float(np.abs(x).max())
    if not peak > PULSE_SNR * noise:
        raise InputError(
            f"no pulse found in {label} of {source or 'the record'}: its largest |v| "
            f"is {peak:.3g} m/s, not above {PULSE_SNR:g} x the noise estimate "
            f"{noise:.3g} m/s (the record is flat or pure noise): check the sensor, "
            "its gain and the trigger")


# -- checking samples ----------------------------------------------------------


def _sample(i: int) -> str:
    return f"sample {i}"


def _check_samples(times, named: dict, where) -> None:
    """Raise on too few, non-finite, unordered or non-uniform samples.

    named: {column name: array with the samples first, or None}, the times among
    them; where(i) names sample i in the messages.
    """
    times = np.asarray(times, np.float64).reshape(-1)
    n = times.size
    if n < MIN_SAMPLES:
        raise InputError(f"the record has {n} samples; at least {MIN_SAMPLES} are "
                         "needed: record longer")
    for name, x in named.items():
        if x is None:
            continue
        x = np.asarray(x, np.float64).reshape(len(x), -1)
        if len(x) != n:
            raise InputError(f"{name} has {len(x)} samples; the times have {n}")
        rows = np.flatnonzero(~np.isfinite(x).all(axis=1))
        if rows.size:
            value = x[rows[0]][~np.isfinite(x[rows[0]])][0]
            raise InputError(f"{name} is {value} at {where(rows[0])}: every sample "
                             "must be finite; fix or drop that row")
    step = np.diff(times)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(f"the times are not strictly increasing: t = {times[i]:g} s "
                         f"at {where(i)} does not come after t = {times[i - 1]:g} s: "
                         "sort the rows or drop the repeated ones")
    median = float(np.median(step))
    bad = np.flatnonzero(np.abs(step / median - 1.0) > UNIFORM_TOLERANCE)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"the sampling is not uniform: the step to {where(i)} (t = {times[i]:g} s) "
            f"is {step[i - 1] * 1e6:.4g} us against the median {median * 1e6:.4g} us, "
            f"off by more than {UNIFORM_TOLERANCE:.0%}: resample to a uniform rate")


# -- files ---------------------------------------------------------------------


def _load_result(path: Path, sensor_radius) -> Record:
    """A dshaft result file: -v_z of each velocity receiver, and the hammer force."""
    result = load_result(path)
    velocity = result.receivers.get("velocity")
    if velocity is None or velocity.ndim != 3 or velocity.shape[-1] != 3:
        raise InputError(f"{str(path)!r} has no /receivers/velocity of shape "
                         "(n, n_receivers, 3): run with velocity receivers")
    force = result.receivers.get("force")
    force = force if force is not None and force.ndim == 1 else None
    return from_sensors(result.times, -velocity[..., 2], force=force,
                        sensor_radius=sensor_radius, source=str(path))


def _load_csv(path: Path, columns: str, caller: dict, sensor_radius) -> Record:
    header, lines, values, comments = _read_csv(path)
    kinds = [_column_kind(name, k, caller) for k, name in enumerate(header)]
    if len(set(header)) < len(header):
        twice = sorted({h for h in header if header.count(h) > 1})
        raise InputError(f"{path.name}: column {twice[0]!r} appears twice: name each "
                         "column once (number channels _1, _2, ...)")
    quantities = [quantity for quantity, _ in kinds]
    for quantity in ("time", "force"):
        if quantities.count(quantity) > 1:
            raise InputError(f"{path.name} has {quantities.count(quantity)} {quantity} "
                             "columns; at most one is allowed")
    if "time" not in quantities:
        raise InputError(f"{path.name} has no time column (header {header}): add "
                         "time_s, time_ms or time_us")
    channels = [k for k, q in enumerate(quantities) if q in ("velocity", "acceleration")]
    if not channels:
        raise InputError(f"{path.name} has no velocity or acceleration column "
                         f"(header {header}): add velocity_m_s or acceleration_m_s2")
    si = values * np.array([factor for _, factor in kinds])
    times = si[:, quantities.index("time")]
    _check_samples(times, dict(zip(header, si.T)),
                   lambda i: f"row {i + 1} (line {lines[i]})")
    velocity = np.stack([_integrate(times, si[:, k]) if quantities[k] == "acceleration"
                         else si[:, k] for k in channels], axis=1)
    force = si[:, quantities.index("force")] if "force" in quantities else None
    if sensor_radius is None and "sensor_radius_m" in comments:
        sensor_radius = _floats(comments["sensor_radius_m"], "sensor_radius_m", path)
    build = from_blows if columns == "blows" else from_sensors
    return build(times, velocity, force=force, sensor_radius=sensor_radius,
                 source=str(path))


def _read_csv(path: Path):
    """(header, line numbers, values (n, n_columns), {comment key: value})."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"record file {str(path)!r} cannot be read as a CSV text "
                         f"file ({exc}): save it as UTF-8 CSV") from None
    comments, body = {}, []
    for number, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if line.startswith("#"):
            key, colon, value = line[1:].partition(":")
            if colon:
                comments[key.strip().lower()] = value.strip()
        elif line:
            body.append((number, line))
    if not body:
        raise InputError(f"record file {str(path)!r} is empty: it needs a header row "
                         "(e.g. time_s,velocity_m_s) and the samples")
    rows = list(csv.reader(line for _, line in body))
    header = [name.strip() for name in rows[0]]
    values = np.empty((len(rows) - 1, len(header)))
    for i, (row, (number, _)) in enumerate(zip(rows[1:], body[1:])):
        if len(row) != len(header):
            raise InputError(f"{path.name} line {number} has {len(row)} fields; the "
                             f"header has {len(header)}: fix the ragged row")
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                raise InputError(f"{path.name} line {number}, column {header[j]!r}: "
                                 f"{cell!r} is not a number") from None
    return header, [number for number, _ in body[1:]], values, comments


def _normal_unit(unit: str) -> str:
    return unit.strip().lower().replace("/", "_").replace("^", "").replace("µ", "u")


def _column_kind(name: str, index: int, caller: dict) -> tuple[str, float]:
    """(quantity, factor to SI) of a header name such as ``velocity_mm_s_2``."""
    quantity, _, rest = name.partition("_")
    tokens = rest.split("_") if rest else []
    if tokens and tokens[-1].isdigit():
        tokens.pop()
    unit = _normal_unit("_".join(tokens)) if tokens else None
    if quantity.lower() not in UNITS or (unit is not None
                                         and unit not in UNITS[quantity.lower()]):
        raise InputError(f"unknown column {name!r} (column {index + 1}): known are "
                         f"{HEADER_NAMES} (velocity and acceleration numbered _1, _2, ...)")
    quantity = quantity.lower()
    given = caller[quantity]
    if given is not None:
        given = _normal_unit(given)
        if given not in UNITS[quantity]:
            raise InputError(f"{quantity}_unit={caller[quantity]!r} is not one of "
                             f"{', '.join(UNITS[quantity])}")
        if unit is not None and unit != given:
            raise InputError(f"column {name!r} says {unit!r} but {quantity}_unit="
                             f"{caller[quantity]!r}: drop one")
    unit = unit or given
    if unit is None:
        raise InputError(f"column {name!r} names no unit: write e.g. {quantity}_"
                         f"{next(iter(UNITS[quantity]))} or pass {quantity}_unit=")
    return quantity, UNITS[quantity][unit]


def _integrate(times: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Velocity from acceleration, drift removed (module docstring)."""
    lead = _pretrigger(acceleration)
    if lead >= PRETRIGGER_MIN:
        acceleration = acceleration - acceleration[:lead].mean()
    steps = 0.5 * (acceleration[1:] + acceleration[:-1]) * np.diff(times)
    velocity = np.concatenate([[0.0], np.cumsum(steps)])
    if lead < PRETRIGGER_MIN:
        since = times - times[0]
        velocity = velocity - since * (velocity @ since) / (since @ since)
    return velocity


def _floats(text: str, name: str, path: Path) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{path.name}: '# {name}: {text}' must be numbers in m, "
                         "comma separated") from None
