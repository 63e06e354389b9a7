"""Thermal integrity profiling (TIP) records: ``TipRecord``, ``load_tip`` and
``write_tip_csv``.

A TIP test (ASTM D7949-14, "Standard Test Methods for Thermal Integrity Profiling
of Concrete Deep Foundations") ties thermal wires to the cage, one per 300 mm of
diameter, usually 4-8; each carries a sensor every 0.3 m and a logger reads them
while the concrete cures. A ``TipRecord`` holds the readings against depth of every
wire at one or more times after the pour, in degC, NaN where a sensor gave nothing.

Files (``load_tip``, read by their signature, not their name):

- CSV, the shape loggers export: a header row naming each column with its unit,
  ``depth_m`` (or ``depth_ft``), one column per wire ending in ``_C`` (or ``_F``:
  Fahrenheit, converted), e.g. ``wire_1_C``, whose name without the unit is the
  wire's (``wire_1``), and, when the file holds several times, ``time_h`` (or
  ``time_min``, ``time_s``, ``time_d``) in time since the pour. Rows are grouped by
  time (ascending), depths strictly increasing within a time, every time at the same
  depths. Lines starting with ``#`` are comments. An empty cell (or ``nan``, ``NA``,
  ``n/a``, ``-``) is a missing reading: NaN. A wire with no reading at all raises:
  dropping it silently would shift the caller's wire angles onto the wrong wires.
- A dshaft result file of a ``drilled_shaft`` run with probes
  (``dshaft.run(scene, probes=cage_probes(scene, ...), output=...)``): the probe
  points are grouped into depths (``-z``, within ``DEPTH_TOLERANCE``), the k-th
  probe of each depth in file order is wire k (the order ``cage_probes`` writes:
  depth by depth, wire by wire), and ``/probes/temperature`` at every sample time
  (``/times``) fills the record.

Noise (``estimate_noise``), unless given: the robust spread of second differences
along depth, pooled over the wires and the times. With two wires or more they are
taken of each wire's departure from the mean of the wires read at that depth,
``D_j = T_j - mean_k T_k``: the head's and the toe's cooling, the record's
strongest curvature, is common to the wires and cancels (a 10 m profile with a
0.7 m roll-off read 1.7 times its 0.1 degC noise without this, 1.0-1.1 times with
it, wires 15 % apart included). For depths ``z_{i-1}, z_i, z_{i+1}`` with steps
``h1, h2`` the combination ``e_i = h2 D_{i-1} - (h1 + h2) D_i + h1 D_{i+1}`` cancels
any straight line exactly, uneven steps included; it is divided by its noise's
standard deviation over ``s``, ``sqrt(sum_l w_l^2 (1 - 1/m_l))`` with ``m_l`` the
wires read at depth ``l`` (one wire: ``D = T`` and the factor is 1; uniform steps:
``sqrt 6`` as for ``T_- - 2 T + T_+``), so that white noise of standard deviation
``s`` gives ``e`` of standard deviation ``s``, and ``s = 1.4826 MAD(e)`` (the MAD of
a normal variable is ``s / 1.4826``). The median ignores what curvature is left
while it covers fewer than half of the samples; it still biases the estimate up a
little. The estimate is never below ``NOISE_FLOOR``, one count of the 12-bit
digital sensors TIP wires use (0.0625 degC): below a count the readings are
quantised, and the MAD of a noiseless or rounded record reads zero.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import warnings
from pathlib import Path

import h5py
import numpy as np

from dshaft import checks
from dshaft.errors import InputError
from dshaft.io import load as load_result

FOOT = 0.3048  # m
# Factors (scale, offset) to SI and degC: value_si = scale * value + offset.
DEPTH_UNITS = {"m": (1.0, 0.0), "ft": (FOOT, 0.0)}
TIME_UNITS = {"s": (1.0, 0.0), "min": (60.0, 0.0), "h": (3600.0, 0.0),
              "d": (86400.0, 0.0)}
TEMPERATURE_UNITS = {"c": (1.0, 0.0), "f": (5.0 / 9.0, -32.0 * 5.0 / 9.0)}
MISSING = ("", "nan", "na", "n/a", "-")
MIN_DEPTHS = 5
TEMPERATURE_RANGE = (-30.0, 100.0)  # degC: fresh concrete and the ground around it
NOISE_FLOOR = 0.0625  # degC, one count of a 12-bit digital sensor
MAD_TO_STD = 1.4826
DEPTH_TOLERANCE = 1e-6  # m: probe depths closer than this are one depth
SAME_DEPTH = 1e-6  # m: two times' depths agree within this


@dataclasses.dataclass(frozen=True, eq=False)
class TipRecord:
    """The thermal-wire readings of one shaft.

    depth: (n,) m below the head, strictly increasing.
    temperature: (n_times, n, n_wires) degC, NaN where a reading is missing (a
      (n, n_wires) array is one time).
    wires: the wires' names, one per column ("wire_1", ...).
    times: (n_times,) s since the pour, or None when the file gave no times (then
      n_times is 1 and the caller says when it was read).
    noise: degC, the standard deviation of a reading's noise.
    source: the file's path, or a description.
    """

    depth: np.ndarray
    temperature: np.ndarray
    wires: tuple[str, ...]
    times: np.ndarray | None
    noise: float
    source: str = ""

    def __post_init__(self):
        depth = np.asarray(self.depth, np.float64).reshape(-1)
        temperature = np.asarray(self.temperature, np.float64)
        if temperature.ndim == 2:
            temperature = temperature[None]
        wires = tuple(str(w) for w in self.wires)
        if temperature.ndim != 3 or temperature.shape[1:] != (depth.size, len(wires)):
            raise InputError(f"TipRecord.temperature has shape {temperature.shape}; it "
                             f"must be (n_times, n_depths={depth.size}, "
                             f"n_wires={len(wires)})")
        if not np.all(np.isfinite(depth)) or np.any(np.diff(depth) <= 0):
            raise InputError("TipRecord.depth must be finite and strictly increasing")
        if len(set(wires)) < len(wires):
            raise InputError(f"TipRecord.wires={wires} names a wire twice")
        times = self.times
        if times is None:
            if temperature.shape[0] != 1:
                raise InputError(f"TipRecord has {temperature.shape[0]} times but "
                                 "times=None: give the times (s since the pour)")
        else:
            times = np.asarray(times, np.float64).reshape(-1)
            if times.size != temperature.shape[0]:
                raise InputError(f"TipRecord.times has {times.size} values; the "
                                 f"temperatures have {temperature.shape[0]} times")
            if (not np.all(np.isfinite(times)) or np.any(times < 0)
                    or np.any(np.diff(times) <= 0)):
                raise InputError("TipRecord.times must be >= 0 s and strictly "
                                 "increasing")
        checks.positive("TipRecord.noise", self.noise, "degC")
        for name, value in (("depth", depth), ("temperature", temperature),
                            ("wires", wires), ("times", times),
                            ("noise", float(self.noise))):
            object.__setattr__(self, name, value)

    @property
    def n_wires(self) -> int:
        return len(self.wires)

    @property
    def n_times(self) -> int:
        return self.temperature.shape[0]


def estimate_noise(temperature, depth) -> float:
    """The reading noise of ``temperature`` (n_times, n, n_wires) degC at ``depth``
    (n,) m, degC (the robust second-difference estimator of the module docstring,
    never below ``NOISE_FLOOR``)."""
    t = np.asarray(temperature, np.float64)
    z = np.asarray(depth, np.float64)
    read = np.isfinite(t).sum(axis=-1, keepdims=True)
    if t.shape[-1] > 1:
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a depth no wire read
            t = t - np.nanmean(t, axis=-1, keepdims=True)
        share = 1.0 - 1.0 / np.maximum(read, 1)  # var(D_j) / s^2
    else:
        share = np.ones_like(t)
    h1, h2 = z[1:-1] - z[:-2], z[2:] - z[1:-1]
    weights = [w[None, :, None] for w in (h2, -(h1 + h2), h1)]
    e = sum(w * t[:, k:k + z.size - 2] for k, w in enumerate(weights))
    var = sum(w**2 * share[:, k:k + z.size - 2] for k, w in enumerate(weights))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = (e / np.sqrt(var))[np.isfinite(e) & (var > 0)]
    if e.size < 3:
        return NOISE_FLOOR
    mad = float(np.median(np.abs(e - np.median(e))))
    return max(MAD_TO_STD * mad, NOISE_FLOOR)


def load_tip(path, noise: float | None = None) -> TipRecord:
    """Read a TIP CSV or a dshaft result file (formats in the module docstring).

    noise: degC, the readings' noise; None estimates it from the data
    (``estimate_noise``).
    """
    if noise is not None:
        checks.positive("noise", noise, "degC")
    path = Path(path)
    if not path.is_file():
        raise InputError(f"TIP file {str(path)!r} does not exist (or is not a file): "
                         "check the path")
    # (h5py.is_hdf5 reads the file's signature; a CSV's reader reports read errors)
    read = _from_result if h5py.is_hdf5(path) else _from_csv
    depth, temperature, wires, times = read(path)
    if noise is None:
        noise = estimate_noise(temperature, depth)
    return TipRecord(depth=depth, temperature=temperature, wires=wires, times=times,
                     noise=float(noise), source=str(path))


def write_tip_csv(record: TipRecord, path, comment: str = "") -> Path:
    """Write ``record`` as ``load_tip`` reads it: ``#`` lines of ``comment``, the
    header ``[time_h,]depth_m,<wire>_C,...`` and one row per time and depth
    (missing readings as empty cells). Returns the path."""
    path = Path(path)
    names = (["time_h"] if record.times is not None else []) + ["depth_m"]
    names += [f"{w}_C" for w in record.wires]
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines.append(",".join(names))
    for k in range(record.n_times):
        lead = [] if record.times is None else [f"{record.times[k] / 3600.0:.6g}"]
        for i, z in enumerate(record.depth):
            cells = ["" if not math.isfinite(v) else f"{v:.4f}"
                     for v in record.temperature[k, i]]
            lines.append(",".join(lead + [f"{z:.4f}"] + cells))
    path.write_text("\n".join(lines) + "\n")
    return path


# -- CSV -------------------------------------------------------------------------


def _from_csv(path: Path):
    header, lines, cells = _read_table(path)
    kinds, wire_columns = _columns(header, path)
    roles = [role for role, _, _ in kinds]
    values = np.array([[_cell(row[j], header[j], number, path, roles[j] == "wire")
                        for j in range(len(header))] for row, number
                       in zip(cells, lines)]).reshape(len(cells), len(header))
    values = values * np.array([k[2][0] for k in kinds]) + np.array(
        [k[2][1] for k in kinds])
    readings = values[:, wire_columns]
    _check_temperatures(readings, [header[j] for j in wire_columns], lines, path)
    if "time" in roles:
        groups, times = _time_groups(values[:, roles.index("time")],
                                     header[roles.index("time")], lines, path)
    else:
        groups, times = [np.arange(len(lines))], None
    depth = _common_depths(values[:, roles.index("depth")], groups, times,
                           header[roles.index("depth")], lines, path)
    temperature = np.stack([readings[g] for g in groups])
    for j, column in enumerate(wire_columns):
        if not np.isfinite(temperature[..., j]).any():
            raise InputError(f"{path.name}: column {header[column]!r} has no readings "
                             "(every cell empty): a dead wire; delete its column (and "
                             "its angle from the wire angles)")
    return depth, temperature, tuple(kinds[j][1] for j in wire_columns), times


def _columns(header, path: Path):
    """(each column's ``_column`` kind, the wire columns' indices), checked."""
    kinds = [_column(name, j, path) for j, name in enumerate(header)]
    roles = [role for role, _, _ in kinds]
    for role in ("depth", "time"):
        if roles.count(role) > 1:
            raise InputError(f"{path.name} has {roles.count(role)} {role} columns; "
                             "give one")
    if "depth" not in roles:
        raise InputError(f"{path.name} has no depth column (header {header}): add "
                         "depth_m (m below the head) or depth_ft")
    wire_columns = [j for j, role in enumerate(roles) if role == "wire"]
    if not wire_columns:
        raise InputError(f"{path.name} has no wire columns (header {header}): name "
                         "each wire's column with its unit, e.g. wire_1_C or wire_1_F")
    names = [kinds[j][1] for j in wire_columns]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"{path.name}: wire {twice[0]!r} has two columns: name each "
                         "wire once")
    return kinds, wire_columns


def _read_table(path: Path):
    """(header names, line numbers of the data rows, the rows' cells as strings)."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"TIP file {str(path)!r} cannot be read as a CSV text file "
                         f"({exc}): save it as UTF-8 CSV") from None
    body = [(number, line) for number, line in enumerate(text.splitlines(), 1)
            if line.strip() and not line.lstrip().startswith("#")]
    if len(body) < 2:
        raise InputError(f"TIP file {str(path)!r} has no data rows: it needs a header "
                         "row (e.g. depth_m,wire_1_C,wire_2_C) and the readings")
    rows = list(csv.reader(line for _, line in body))
    header = [name.strip() for name in rows[0]]
    for row, (number, _) in zip(rows[1:], body[1:]):
        if len(row) != len(header):
            raise InputError(f"{path.name} line {number} has {len(row)} fields; the "
                             f"header has {len(header)}: fix the ragged row")
    return header, [number for number, _ in body[1:]], rows[1:]


def _column(name: str, index: int, path: Path):
    """(role "depth" | "time" | "wire", wire name or None, (scale, offset))."""
    stem, _, suffix = name.rpartition("_")
    unit = suffix.lower()
    if stem.lower() == "depth" and unit in DEPTH_UNITS:
        return "depth", None, DEPTH_UNITS[unit]
    if stem.lower() == "time" and unit in TIME_UNITS:
        return "time", None, TIME_UNITS[unit]
    if stem and stem.lower() not in ("depth", "time") and unit in TEMPERATURE_UNITS:
        return "wire", stem, TEMPERATURE_UNITS[unit]
    known = {"depth": "m, ft", "time": "h, min, s, d"}.get(
        (stem or suffix).lower(), "C, F (wire temperatures)")
    raise InputError(f"{path.name}: column {index + 1} {name!r} has an unknown unit "
                     f"suffix {('_' + suffix) if stem else '(none)'}: known are "
                     f"{known}; the header reads depth_m|depth_ft, [time_h|time_min|"
                     "time_s|time_d,] then one column a wire ending in _C or _F")


def _cell(text: str, column: str, line: int, path: Path, may_miss: bool) -> float:
    text = text.strip()
    if text.lower() in MISSING:
        if may_miss:
            return math.nan
        raise InputError(f"{path.name} line {line}, column {column!r}: the cell is "
                         "empty; every row needs its depth (and time)")
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path.name} line {line}, column {column!r}: {text!r} is "
                         "not a number (leave a missing reading empty)") from None
    if not math.isfinite(value):
        raise InputError(f"{path.name} line {line}, column {column!r}: {text!r} is "
                         "not finite (leave a missing reading empty)")
    return value


def _check_temperatures(readings, names, lines, path):
    low, high = TEMPERATURE_RANGE
    with np.errstate(invalid="ignore"):
        bad = np.argwhere((readings < low) | (readings > high))
    if bad.size:
        i, j = bad[0]
        raise InputError(f"{path.name} line {lines[i]}, column {names[j]!r}: "
                         f"{readings[i, j]:.4g} degC lies outside [{low:g}, {high:g}] "
                         "degC, the range of curing concrete and soil (wrong unit? "
                         "Fahrenheit columns end in _F)")


def _time_groups(time, column, lines, path):
    """(row indices of each time, the times s), rows grouped by ascending time."""
    if np.any(time < 0):
        i = int(np.argmax(time < 0))
        raise InputError(f"{path.name} line {lines[i]}, column {column!r}: "
                         f"{time[i]:g} s since the pour is negative; times must be "
                         ">= 0")
    step = np.diff(time)
    if np.any(step < 0):
        i = int(np.argmax(step < 0)) + 1
        raise InputError(f"{path.name} line {lines[i]}, column {column!r}: time "
                         f"{time[i] / 3600:g} h comes after {time[i - 1] / 3600:g} h; "
                         "the times must not decrease: group the rows by time, in "
                         "ascending order")
    starts = np.concatenate([[0], np.flatnonzero(step > 0) + 1, [time.size]])
    groups = [np.arange(a, b) for a, b in itertools.pairwise(starts)]
    return groups, time[starts[:-1]]


def _common_depths(depth, groups, times, column, lines, path):
    """The depths every time shares (checked: increasing, enough, the same)."""
    for k, g in enumerate(groups):
        step = np.diff(depth[g])
        if np.any(step <= 0):
            i = g[int(np.argmax(step <= 0)) + 1]
            what = "repeats" if depth[i] == depth[i - 1] else "is above"
            raise InputError(f"{path.name} line {lines[i]}, column {column!r}: depth "
                             f"{depth[i]:g} m {what} the previous row's "
                             f"{depth[i - 1]:g} m; depths must be strictly increasing "
                             "within each time")
        if depth[g[0]] < 0:
            raise InputError(f"{path.name} line {lines[g[0]]}, column {column!r}: "
                             f"depth {depth[g[0]]:g} m is above the head; depths are "
                             ">= 0 m below the head: drop readings above it")
        if g.size < MIN_DEPTHS:
            when = "" if times is None else f" at {times[k] / 3600:g} h"
            raise InputError(f"{path.name} has {g.size} depths{when}; at least "
                             f"{MIN_DEPTHS} are needed for a profile")
    first = depth[groups[0]]
    for k, g in enumerate(groups[1:], 1):
        here = depth[g]
        if here.size == first.size and np.all(np.abs(here - first) <= SAME_DEPTH):
            continue
        missing = [z for z in first if not np.any(np.abs(here - z) <= SAME_DEPTH)]
        extra = [z for z in here if not np.any(np.abs(first - z) <= SAME_DEPTH)]
        raise InputError(
            f"{path.name}: the rows at {times[k] / 3600:g} h (from line "
            f"{lines[g[0]]}) are not at the depths of {times[0] / 3600:g} h: "
            f"missing {_listed(missing)}, extra {_listed(extra)} m; every time must "
            "have the same depths (leave a missing reading's cell empty)")
    return first


def _listed(values, most=5) -> str:
    if not values:
        return "none"
    shown = ", ".join(f"{v:g}" for v in values[:most])
    return shown + (f" (+{len(values) - most} more)" if len(values) > most else "")


# -- dshaft result files ---------------------------------------------------------


def _from_result(path: Path):
    """(depth, temperature, wires, times) of a ``drilled_shaft`` run's probes."""
    result = load_result(path)
    if result.builder != "drilled_shaft":
        raise InputError(f"{str(path)!r} is a {result.builder!r} result; TIP records "
                         "come from a drilled_shaft run")
    points, temperature = (result.probes.get(k) for k in ("points", "temperature"))
    if points is None or temperature is None or temperature.ndim != 2:
        raise InputError(f"{str(path)!r} has no /probes/temperature: run with probes, "
                         "e.g. probes=dshaft.thermal.run.cage_probes(scene)")
    depth = -np.asarray(points, np.float64)[:, 2]
    order = np.argsort(depth, kind="stable")
    cut = np.flatnonzero(np.diff(depth[order]) > DEPTH_TOLERANCE) + 1
    levels = np.split(order, cut)
    counts = {len(level) for level in levels}
    if len(counts) > 1:
        sizes = [(float(depth[level].mean()), len(level)) for level in levels]
        odd = [f"{z:.3f} m ({n})" for z, n in sizes if n != sizes[0][1]]
        raise InputError(f"{str(path)!r}: the probes are not one per wire at every "
                         f"depth: {sizes[0][1]} at {sizes[0][0]:.3f} m but "
                         f"{', '.join(odd[:5])}; place them with cage_probes")
    index = np.stack([np.sort(level) for level in levels])  # (n, n_wires), file order
    values = np.asarray(temperature, np.float64)[:, index]
    low, high = TEMPERATURE_RANGE
    if not np.all((values >= low) & (values <= high)):
        k, i, j = np.argwhere(~((values >= low) & (values <= high)))[0]
        raise InputError(f"{str(path)!r}: probe {index[i, j]} reads "
                         f"{values[k, i, j]:.4g} degC at t = {result.times[k]:g} s, "
                         f"outside [{low:g}, {high:g}] degC")
    if len(levels) < MIN_DEPTHS:
        raise InputError(f"{str(path)!r} has probes at {len(levels)} depths; at least "
                         f"{MIN_DEPTHS} are needed for a profile")
    wires = tuple(f"wire_{k + 1}" for k in range(index.shape[1]))
    return (depth[index].mean(axis=1), values, wires,
            np.asarray(result.times, np.float64))

