"""``Report``: what an inversion found, with intervals, in a form that prints, plots
and saves.

Every number is ``{"value", "low", "high"}``: the posterior's optimum and its 90 %
credible interval (5th and 95th percentiles). Depths are metres below the head.
``verdict`` uses the terms of an ASTM D5882 report: "intact" (no impedance change
the records support), "defect" (one or more, listed), "inconclusive" (the records
neither show a defect nor rule one out, e.g. a weak Bayes factor or no toe echo;
``notes`` says why).
"""

from __future__ import annotations

import dataclasses
import json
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
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            path.write_text(json.dumps(self.to_json(), indent=2))
            return path
        if suffix not in (".h5", ".hdf5"):
            raise InputError(f"report path {str(path)!r}: the suffix must be .json, "
                             ".h5 or .hdf5")
        with h5py.File(path, "w") as f:
            f.attrs["report"] = json.dumps(self.to_json())
            for k, rec in enumerate(self.records):
                g = f.create_group(f"records/{k}")
                for name, value in rec.items():
                    g[name] = np.asarray(value)
            if self.profile:
                g = f.create_group("profile")
                for name, value in self.profile.items():
                    g[name] = np.asarray(value)
            for k, draws in enumerate(self.samples):
                g = f.create_group(f"samples/{k}")
                for name, value in draws.items():
                    g[name] = np.asarray(value)
        return path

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
