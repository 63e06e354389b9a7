"""``Report``: what an inversion found, with intervals, in a form that prints, plots
and saves.

Every number is ``{"value", "low", "high"}``: the posterior's optimum and its 90 %
credible interval (5th and 95th percentiles). Depths are metres below the head.
``verdict`` uses the terms of an ASTM D5882 report: "intact" (no impedance change
the records support), "defect" (one or more, listed), "inconclusive" (the records
neither show a defect nor rule one out, e.g. a weak Bayes factor or no toe echo;
``notes`` says why).

``TipReport`` is the same for thermal integrity profiling (``inverse.tip``, ASTM
D7949): "intact", "anomaly" or "inconclusive", with the radius against depth and
angle, the cover per wire and the cage's offset, beside practice's linear rule.
Both save to ``.json`` or ``.h5``/``.hdf5`` through one writer; ``load_report``
reads either kind back as its ``to_json`` object, ``TipReport.load`` as a report.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import h5py
import numpy as np

from dshaft.errors import InputError

VERDICTS = ("intact", "defect", "inconclusive")


def interval(value, samples) -> dict:
    """``{"value", "low", "high"}`` from the optimum and posterior samples."""
    lo, hi = np.percentile(np.asarray(samples, float), [5.0, 95.0])
    v = float(value)
    return {"value": v, "low": float(min(lo, v)), "high": float(max(hi, v))}


@dataclasses.dataclass
class Report:
    """The result of ``inverse.sonic_echo.invert``.

    verdict: one of ``VERDICTS``; ``summary`` says it in a sentence.
    length, wave_speed: intervals (m, m/s). defects: list of ``{"kind", "top",
    "thickness", "area_ratio"}``, each number an interval, sorted by ``top``.
    evidence: log evidence by model order (number of defects). misfit: the
    relative L2 misfit ``|d - m| / |d|`` of the chosen model over all records.
    seconds: wall time. model: "1d" or "3d". toe: ``{"toe_ratio": interval}``;
    soil: the scales of the prior soil's shaft stiffness and damping.
    records: per record ``{"times", "measured", "fitted"}`` (n,), (n, n_sensors).
    profile: ``{"depth", "value", "low", "high"}``: the impedance over the nominal
    one against depth, with its 90 % band. samples: per defect, posterior draws
    of ``top`` and ``area_ratio`` (for the plots). orders: per order its log
    evidence, misfit and defects. notes: what the verdict rests on.
    """

    verdict: str
    summary: str
    length: dict
    wave_speed: dict
    defects: list
    evidence: dict
    misfit: float
    seconds: float
    model: str = "1d"
    toe: dict = dataclasses.field(default_factory=dict)
    soil: dict = dataclasses.field(default_factory=dict)
    records: list = dataclasses.field(default_factory=list)
    profile: dict = dataclasses.field(default_factory=dict)
    samples: list = dataclasses.field(default_factory=list)
    orders: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)

    def to_json(self) -> dict:
        """The report as one JSON-able object (the CLI's ``--json``)."""
        return {
            "verdict": self.verdict, "summary": self.summary,
            "length": self.length, "wave_speed": self.wave_speed,
            "defects": self.defects,
            "evidence": {str(k): v for k, v in self.evidence.items()},
            "misfit": self.misfit, "seconds": self.seconds, "model": self.model,
            "toe": self.toe, "soil": self.soil, "orders": self.orders,
            "notes": self.notes,
        }

    def save(self, path) -> Path:
        """Write the report: ``.json`` (the ``to_json`` object) or ``.h5``/``.hdf5``
        (the same object as the ``report`` attribute, with the records, the
        profile and the posterior samples as datasets)."""
        return _save(path, self.to_json(), {"records": self.records,
                                            "profile": self.profile,
                                            "samples": self.samples})

    def __str__(self) -> str:
        lines = [f"verdict: {self.verdict} - {self.summary}",
                 f"length     {_fmt(self.length, 'm')}",
                 f"wave speed {_fmt(self.wave_speed, 'm/s', 0)}"]
        for d in self.defects:
            lines.append(f"  {d['kind']:<9} top {_fmt(d['top'], 'm')}, thickness "
                         f"{_fmt(d['thickness'], 'm')}, area ratio "
                         f"{_fmt(d['area_ratio'], '', 2)}")
        lines.append("log evidence by defects: " + ", ".join(
            f"{k}: {v:.1f}" for k, v in self.evidence.items()))
        lines.append(f"misfit {self.misfit:.3f}, {self.seconds:.1f} s ({self.model})")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


TIP_VERDICTS = ("intact", "anomaly", "inconclusive")


@dataclasses.dataclass
class TipReport:
    """The result of ``inverse.tip.invert``: thermal integrity profiling (ASTM
    D7949) of one shaft from its thermal-wire records.

    verdict: one of ``TIP_VERDICTS``; ``summary`` says it in a sentence.
    anomalies: list of ``{"top", "thickness", "area_change", "angle"}``, each an
      interval: top and thickness m, area_change the fractional change of the
      cross-section's area (negative for a neck or an inclusion), angle degrees
      (the sector it is centred on).
    radius_profile: ``{"depth", "radius", "low", "high"}`` lists, m: the effective
      radius ``sqrt(A / pi)`` of the cross-section's area A against depth, with its
      90 % band.
    sectors: ``{"angles", "depth", "radius", "low", "high"}``: per sector (angles
      in degrees, counter-clockwise from +x, the frame of the wires' angles) the
      radius against depth, m; ``radius``, ``low``, ``high`` are one list per
      sector.
    cover: per wire ``{"wire", "angle", "value", "low", "high"}``, m: the mean
      concrete cover outside that wire.
    cage_offset: ``{"x", "y", "magnitude"}`` intervals, m: the cage's centre from
      the shaft's axis.
    linear_rule: practice's answer (the temperature-to-radius rule scaled to the
      average radius or the poured volume) with ``verdict``, ``anomalies``,
      ``radius_profile``, ``cover`` and ``cage_offset`` in the shapes above; where
      the rule gives no interval, low == high == value.
    parameters: the fitted mix, site and soil numbers as intervals (e.g.
      ``heat_scale``, ``placement_temperature`` degC, ``soil_conductivity``
      W/(m K), ``time_h`` h).
    misfit: rms residual, degC. seconds: wall time.
    records: per record ``{"depth", "times", "measured", "fitted", "wires"}``:
      depth (n,) m, times (n_times,) s or None, temperatures (n_times, n,
      n_wires) degC (NaN where a reading is missing), the wires' names.
    notes: what the verdict rests on.
    """

    verdict: str
    summary: str
    anomalies: list
    radius_profile: dict
    sectors: dict
    cover: list
    cage_offset: dict
    linear_rule: dict
    parameters: dict
    misfit: float
    seconds: float
    records: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)

    def to_json(self) -> dict:
        """The report as one strict-JSON object (the CLI's ``--json``): every field
        but the records, plus ``"method": "tip"``; numpy values become numbers and
        lists, NaN and infinities ``None`` (null)."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if f.name != "records"}
        return _plain({"method": "tip", **fields})

    def save(self, path) -> Path:
        """Write the report: ``.json`` (the ``to_json`` object) or ``.h5``/``.hdf5``
        (the same object as the ``report`` attribute, the records as datasets
        ``records/<k>/<name>``)."""
        return _save(path, self.to_json(), {"records": self.records})

    @classmethod
    def load(cls, path) -> TipReport:
        """A report written by ``save``; from ``.json`` without its records."""
        obj = load_report(path)
        if obj.get("method") != "tip":
            raise InputError(f"report file {str(path)!r} is not a TIP report "
                             f"(method={obj.get('method')!r}, expected 'tip')")
        names = {f.name for f in dataclasses.fields(cls)}
        report = cls(**{k: v for k, v in obj.items() if k in names})
        if Path(path).suffix.lower() != ".json":
            with h5py.File(path, "r") as f:
                tree = _read_tree(f["records"]) if "records" in f else {}
            report.records = [tree[k] for k in sorted(tree, key=int)]
        return report

    def __str__(self) -> str:
        rule = self.linear_rule or {}
        lines = [f"verdict: {self.verdict} - {self.summary}",
                 f"linear rule's verdict: {rule.get('verdict', '-')}"]
        for who, anomalies in (("anomalies", self.anomalies),
                               ("linear rule's anomalies", rule.get("anomalies", []))):
            lines.append(f"{who}: {len(anomalies) or 'none'}")
            lines += [f"  top {_q(a['top'], 'm')}, thickness {_q(a['thickness'], 'm')}, "
                      f"area change {_q(a['area_change'], '%', 1, 100.0)}, angle "
                      f"{_q(a['angle'], 'deg', 0)}" + _round(a) for a in anomalies]
        radius = self.radius_profile
        if radius and len(radius.get("radius", [])):
            r = np.asarray(radius["radius"], float)
            k = int(np.nanargmin(r))
            lines.append(f"smallest effective radius {r[k]:.3f} m at "
                         f"{radius['depth'][k]:.2f} m (90 % band "
                         f"{radius['low'][k]:.3f} to {radius['high'][k]:.3f} m)")
        lines.append("cage offset:  " + _offset(self.cage_offset))
        if rule.get("cage_offset"):
            lines.append("  linear rule " + _offset(rule["cage_offset"]))
        theirs = {c["wire"]: c for c in rule.get("cover", [])}
        lines.append(f"{'cover per wire':<25}{'ours (90 %)':<28}linear rule")
        for c in self.cover:
            other = theirs.get(c["wire"])
            lines.append(f"  {c['wire']:<12}{_num(c['angle'], 0):>5} deg  "
                         f"{_q(c, 'm', 3):<28}{_q(other, 'm', 3) if other else '-'}")
        if self.parameters:
            lines.append("parameters: " + ", ".join(
                f"{k} {_q(v, '', 3)}" for k, v in self.parameters.items()))
        lines.append(f"misfit {_num(self.misfit, 3)} C rms, {_num(self.seconds, 1)} s")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def load_report(path) -> dict:
    """The ``to_json`` object of a saved report (either format)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"report file {str(path)!r} does not exist")
    if path.suffix.lower() == ".json":
        return json.loads(path.read_text())
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["report"])


def _fmt(q: dict, unit: str, digits: int = 2) -> str:
    return (f"{q['value']:.{digits}f} [{q['low']:.{digits}f}, {q['high']:.{digits}f}]"
            f"{' ' + unit if unit else ''}")


def _save(path, obj: dict, arrays: dict) -> Path:
    """Write ``obj`` (a JSON-able object) to ``.json``, or to ``.h5``/``.hdf5`` as
    the ``report`` attribute with ``arrays`` (name -> a dict, a list of dicts or
    an array; empty ones and None skipped) as a tree of datasets."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        path.write_text(json.dumps(obj, indent=2))
        return path
    if suffix not in (".h5", ".hdf5"):
        raise InputError(f"report path {str(path)!r}: the suffix must be .json, "
                         ".h5 or .hdf5")
    with h5py.File(path, "w") as f:
        f.attrs["report"] = json.dumps(obj)
        for name, value in arrays.items():
            _write_tree(f, name, value)
    return path


def _write_tree(group, name: str, value) -> None:
    """``value`` under ``group[name]``: a dict as a group of its keys, a list of
    dicts as a group ``0``, ``1``, ...; strings as variable-length UTF-8."""
    if value is None or (isinstance(value, dict | list | tuple) and not len(value)):
        return
    if isinstance(value, dict) or (isinstance(value, list | tuple)
                                   and all(isinstance(v, dict) for v in value)):
        items = value.items() if isinstance(value, dict) else enumerate(value)
        sub = group.create_group(name)
        for key, item in items:
            _write_tree(sub, str(key), item)
        return
    array = np.asarray(value)
    if array.dtype.kind == "U":  # h5py stores no numpy unicode arrays
        array = array.astype(h5py.string_dtype())
    group[name] = array


def _read_tree(group) -> dict:
    """The inverse of ``_write_tree`` for a group: nested dicts of arrays (string
    datasets as lists of str)."""
    out = {}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = _read_tree(item)
        elif h5py.check_string_dtype(item.dtype) is not None:
            out[key] = item.asstr()[()].tolist()
        else:
            out[key] = item[()]
    return out


def _plain(value):
    """``value`` with numpy scalars and arrays as Python numbers and lists, tuples
    as lists and non-finite floats as None, so that it is strict JSON."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _num(x, digits: int) -> str:
    """A number, or '-' for None/NaN (a null in a loaded report)."""
    if x is None or not math.isfinite(x):
        return "-"
    text = f"{x:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text  # "-0"


def _q(q: dict, unit: str, digits: int = 2, scale: float = 1.0) -> str:
    """An interval ``value [low, high] unit``; the value alone where low == high
    (a number the linear rule gives no interval for)."""
    v, lo, hi = (None if q.get(k) is None else scale * q[k]
                 for k in ("value", "low", "high"))
    none = _num(lo, digits) == _num(hi, digits) == "-"
    band = "" if lo == hi or none else f" [{_num(lo, digits)}, {_num(hi, digits)}]"
    return f"{_num(v, digits)}{band}{' ' + unit if unit else ''}"


def _round(anomaly: dict) -> str:
    """How much of the circumference an anomaly covers, where the report says."""
    share = anomaly.get("circumference")
    return "" if share is None else f", {_num(100.0 * share, 0)} % of the circumference"


def _offset(offset: dict) -> str:
    if not offset:
        return "-"
    return ", ".join(f"{k} {_q(offset[k], 'mm', 0, 1e3)}"
                     for k in ("x", "y", "magnitude") if k in offset)
