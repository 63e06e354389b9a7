"""The blind Class-A benchmark of the sonic-echo inversion for ``dshaft bench``:
``sonic_echo_benchmark(quick)``, registered through the ``dshaft.bench`` entry
point as ``SECTIONS`` (key ``"inverse.sonic_echo"``).

Each shaft of ``inverse.synthetic.catalogue()`` (48: 10 intact, 30 single
defects, 8 pairs; --quick: the first 2 intact and the first 6 others in
catalogue order) is recorded (``synthetic.record``: the fine 1-D truth, 2 %
noise, 4 blows, seed = the shaft's number; the force dropped, as in a pulse-echo
test) and inverted blind (``sonic_echo.invert`` with ``ShaftPrior(**prior_for(
shaft, seed))``, model "1d", ``max_defects=2``). ``prior_for`` tells the as-built
length (the truth's, searched within +-10 %) and the speed within 3500-4500 m/s.

Scoring (``inverse.validation``'s): a true defect is *detected* when the verdict
is "defect" and a reported defect with the same sign of area change (a bulge
larger, every other kind smaller) has its top within max(0.05 L, 0.5 m) of the
true top, reported defects matched one to one, closest first. Rows:

- ``pod_area_*`` / ``pod_depth_*``: detected fraction by ``synthetic.AREA_BINS``
  (|1 - area ratio|) and ``DEPTH_BINS`` (mid-depth / D); ``pod_target``: the
  area losses of 10 % or more with mid-depth under 20 D (target 90 %);
  ``pod_echo_snr_*``: detected fraction by the defect's echo over the averaged
  record's noise (``echo_snr``: the most the noiseless record changes when the
  defect is taken out), which says what is missed for want of signal (soil
  damping leaves a 10 % neck at 20 D below the noise in stiff soils) and what
  by the method;
- ``false_positive_rate``: intact shafts with the verdict "defect" (target
  <= 5 %; ``inconclusive_rate_intact`` beside it);
- ``depth_error_*``: |top error| / L over detected defects, median and 90th
  percentile (target: the 90th within 2 %); ``area_ratio_error_*``: the same
  for the area ratio against the truth's (for inclusions and soft toes the
  truth's section ratio, not an impedance ratio);
- ``length_error_*``: |L - L_true| / L_true over every shaft (target: the 90th
  within 3 %). ``prior_for`` tells the true length, and an inversion that sees
  no toe echo reports the prior's length: ``length_from_prior`` is the fraction
  of shafts so reported (their length error is 0 by construction);
- ``coverage_*``: the fraction of 90 % intervals holding the truth, for the
  length and for the top and area ratio of detected defects (target 85-95 %);
- ``seconds_*``: the wall time per inversion, compilation included (target: the
  median under 30 s);
- ``inverse_3d``: full runs only, when ``inverse.shaft3d`` exists: the 3-D
  inversion of the 3-D records (``synthetic.record(model="3d")``) of the two
  shortest defective shafts; otherwise a skipped row with the reason.

Per-shaft rows (truth, prior, report, verdict, seconds, or the error raised) are
written after every shaft to ``rows_path`` (default ``$DSHAFT_INVERSE_BENCH_ROWS``
or ``out/inverse_bench/sonic_echo[_quick].json`` under the working directory),
so an interrupted run keeps them; ``summarise(load_rows(path))`` recomputes the
table.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import time
from pathlib import Path

import numpy as np

import dshaft
from dshaft.bench.registry import Section
from inverse import sonic_echo, synthetic
from inverse.prior import ShaftPrior
from inverse.validation import coverage_checks, match_defects, sign, window

ROWS_ENV = "DSHAFT_INVERSE_BENCH_ROWS"
MAX_DEFECTS = 2
QUICK_INTACT, QUICK_DEFECTIVE = 2, 6
# Targets (the brief's Class-A goals).
DEPTH_TARGET = 0.02  # of L
LENGTH_TARGET = 0.03
POD_TARGET = 0.9  # area loss >= POD_AREA, mid-depth < POD_DEPTH D
POD_AREA, POD_DEPTH = 0.10, 20.0
FALSE_POSITIVE_TARGET = 0.05
COVERAGE_TARGET = (0.85, 0.95)
SECONDS_TARGET = 30.0
# 3-D inversions in a full run (each takes tens of minutes on 2 cores; the
# environment variable DSHAFT_INVERSE_BENCH_3D overrides, 0 skips them).
N_3D = int(os.environ.get("DSHAFT_INVERSE_BENCH_3D", "1"))


def default_path(quick: bool) -> Path:
    """Where the per-shaft rows go unless told (module docstring)."""
    env = os.environ.get(ROWS_ENV)
    if env:
        return Path(env)
    return Path("out") / "inverse_bench" / f"sonic_echo{'_quick' if quick else ''}.json"


def chosen(shafts: list, quick: bool) -> list:
    """The catalogue, or its first ``QUICK_INTACT`` intact and first
    ``QUICK_DEFECTIVE`` defective shafts (catalogue order) in quick mode."""
    if not quick:
        return list(shafts)
    intact = [s for s in shafts if s.intact][:QUICK_INTACT]
    defective = [s for s in shafts if not s.intact][:QUICK_DEFECTIVE]
    keep = {s.name for s in intact + defective}
    return [s for s in shafts if s.name in keep]


def shaft_seed(shaft) -> int:
    """The seed of a catalogue shaft: its number (``S07`` -> 7)."""
    return int(shaft.name.lstrip("S"))


def invert_shaft(shaft, model: str = "1d", max_defects: int = MAX_DEFECTS) -> dict:
    """One per-shaft row: record, invert, and what came out (or the error)."""
    seed = shaft_seed(shaft)
    prior = synthetic.prior_for(shaft, seed)
    row = {"name": shaft.name, "model": model, "seed": seed, "truth": shaft.as_dict(),
           "prior": {"length": prior["length"],
                     "wave_speed_range": list(prior["wave_speed_range"]),
                     "soil_vs": [s.shear_wave_speed for s in prior["soil"]]}}
    t0 = time.perf_counter()
    try:
        record = dataclasses.replace(synthetic.record(shaft, model=model, seed=seed),
                                     force=None)
        t1 = time.perf_counter()
        report = sonic_echo.invert(record, ShaftPrior(**prior), model=model,
                                   max_defects=max_defects, seed=seed)
    except Exception as exc:  # noqa: BLE001 - a failed shaft is a result
        row.update(verdict=None, error=f"{type(exc).__name__}: {exc}",
                   seconds=time.perf_counter() - t0)
        return row
    out = report.to_json()
    out.pop("orders", None)
    row.update(verdict=report.verdict, seconds=float(report.seconds),
               record_seconds=t1 - t0, report=out,
               echo_snr=echo_snr(shaft, float(record.noise[0]), model))
    return row


def echo_snr(shaft, noise: float, model: str = "1d") -> list:
    """Per true defect, how far its echo stands above the averaged record's noise:
    the largest change of the noiseless head velocity that removing the defect
    makes, over ``noise`` (m/s). Below about 3 no inversion can see it; this
    separates what is missed for want of signal from what is missed by the
    method."""
    if not shaft.defects:
        return []
    duration = synthetic.default_duration(shaft)

    def clean(s):
        r = dshaft.run(synthetic.scene(s, model), duration=duration, energy=False,
                       sample_every=1)
        return np.asarray(r.times), -np.asarray(r.receivers["velocity"])[:, 0, 2]

    times, full = clean(shaft)
    out = []
    for j in range(len(shaft.defects)):
        rest = tuple(d for k, d in enumerate(shaft.defects) if k != j)
        t, v = clean(dataclasses.replace(shaft, defects=rest))
        change = np.max(np.abs(np.interp(times, t, v) - full))
        out.append(float(change / noise))
    return out


def save_rows(path: Path, rows: list, meta: dict) -> None:
    """Write ``{"meta", "rows"}`` to ``path`` (atomically: a crash mid-write
    keeps the previous file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=float))
    tmp.replace(path)


def load_rows(path) -> list:
    """The per-shaft rows of a saved run."""
    return json.loads(Path(path).read_text())["rows"]


# --- the table ----------------------------------------------------------------------


def score(row: dict) -> dict:
    """One per-shaft row scored: per true defect (bins, detected, errors,
    interval checks), the length error and the interval checks of the shaft."""
    truth = row["truth"]
    length, diameter = truth["length"], truth["diameter"]
    report = row.get("report")
    defects = []
    reported = report["defects"] if report else []
    matches = match_defects(truth["defects"], reported, window(length))
    detected = row.get("verdict") == "defect"
    shaft = synthetic.Shaft.from_dict(truth)
    snr = row.get("echo_snr") or [None] * len(truth["defects"])
    for t, j, defect, ratio in zip(truth["defects"], matches, shaft.defects, snr):
        bins = synthetic.defect_bins(defect, diameter)
        hit = detected and j is not None
        d = {"kind": t["kind"], "sign": sign(t["area_ratio"]), "area_bin": bins[0],
             "depth_bin": bins[1], "change": abs(1.0 - t["area_ratio"]),
             "depth_d": (t["top"] + 0.5 * t["thickness"]) / diameter,
             "detected": hit, "snr": ratio}
        if hit:
            r = reported[j]
            d["top_error"] = abs(r["top"]["value"] - t["top"]) / length
            d["area_error"] = abs(r["area_ratio"]["value"] - t["area_ratio"])
        defects.append(d)
    out = {"intact": not truth["defects"], "verdict": row.get("verdict"),
           "seconds": row.get("seconds"), "defects": defects, "checks": []}
    if report:
        out["length_error"] = abs(report["length"]["value"] - length) / length
        told = row.get("prior", {}).get("length")
        out["length_from_prior"] = (told is not None and abs(
            report["length"]["value"] - told) <= 1e-6 * told)
        kept = [j if detected else None for j in matches]
        out["checks"] = [c for c in coverage_checks(truth, report, kept)
                         if c[0] != "wave_speed"]
    return out


def _row(name, values, unit, target="-", met=None, stat=None):
    """A table row: ``values`` reduced by ``stat`` (None: a fraction of Trues)."""
    values = [v for v in values if v is not None]
    if not values:
        value = None
    elif stat is None:
        value = float(np.mean(values))
    else:
        value = float(stat(values))
    ok = "-" if met is None or value is None else ("yes" if met(value) else "no")
    return {"name": name, "value": value, "unit": unit, "n": len(values),
            "target": target, "met": ok}


def _p90(values):
    return np.percentile(values, 90.0)


def _pod_rows(defects: list) -> list:
    rows = []
    for k, (lo, hi) in enumerate(synthetic.AREA_BINS):
        rows.append(_row(f"pod_area_{lo:.0%}-{hi:.0%}",
                         [d["detected"] for d in defects if d["area_bin"] == k], "-"))
    for k, (lo, hi) in enumerate(synthetic.DEPTH_BINS):
        top = "inf" if math.isinf(hi) else f"{hi:g}"
        rows.append(_row(f"pod_depth_{lo:g}-{top}D",
                         [d["detected"] for d in defects if d["depth_bin"] == k], "-"))
    target = [d["detected"] for d in defects
              if d["sign"] < 0 and d["change"] >= POD_AREA and d["depth_d"] < POD_DEPTH]
    rows.append(_row("pod_target", target, "-", f">= {POD_TARGET:.0%}",
                     lambda v: v >= POD_TARGET))
    for lo, hi in ((0.0, 3.0), (3.0, 10.0), (10.0, math.inf)):
        rows.append(_row(f"pod_echo_snr_{lo:g}-{hi:g}",
                         [d["detected"] for d in defects if d.get("snr") is not None
                          and lo <= d["snr"] < hi], "-"))
    return rows


def summarise(rows: list) -> list:
    """The benchmark's table from per-shaft rows (1-D rows only)."""
    scored = [score(r) for r in rows if r.get("model", "1d") == "1d"]
    defects = [d for s in scored for d in s["defects"]]
    found = [d for d in defects if d["detected"]]
    intact = [s for s in scored if s["intact"]]
    lo, hi = COVERAGE_TARGET
    in_window = lambda v: lo <= v <= hi
    checks = [c for s in scored for c in s["checks"]]
    table = _pod_rows(defects)
    table += [
        _row("false_positive_rate", [s["verdict"] == "defect" for s in intact], "-",
             f"<= {FALSE_POSITIVE_TARGET:.0%}", lambda v: v <= FALSE_POSITIVE_TARGET),
        _row("inconclusive_rate_intact",
             [s["verdict"] == "inconclusive" for s in intact], "-"),
        _row("depth_error_median", [d["top_error"] for d in found], "L",
             stat=np.median),
        _row("depth_error_p90", [d["top_error"] for d in found], "L",
             f"<= {DEPTH_TARGET}", lambda v: v <= DEPTH_TARGET, _p90),
        _row("area_ratio_error_median", [d["area_error"] for d in found], "-",
             stat=np.median),
        _row("area_ratio_error_p90", [d["area_error"] for d in found], "-", stat=_p90),
        _row("length_error_median", [s.get("length_error") for s in scored], "-",
             stat=np.median),
        _row("length_error_p90", [s.get("length_error") for s in scored], "-",
             f"<= {LENGTH_TARGET}", lambda v: v <= LENGTH_TARGET, _p90),
        _row("length_from_prior", [s.get("length_from_prior") for s in scored], "-"),
    ]
    for name in ("length", "top", "area_ratio"):
        table.append(_row(f"coverage_{name}", [ok for q, ok in checks if q == name],
                          "-", f"{lo:.0%}-{hi:.0%}", in_window))
    table += [
        _row("coverage_all", [ok for _, ok in checks], "-", f"{lo:.0%}-{hi:.0%}",
             in_window),
        _row("seconds_median", [s["seconds"] for s in scored], "s",
             f"< {SECONDS_TARGET:g}", lambda v: v < SECONDS_TARGET, np.median),
        _row("seconds_max", [s["seconds"] for s in scored], "s", stat=max),
        _row("failed_inversions", [s["verdict"] is None for s in scored], "-",
             "0", lambda v: v == 0),
    ]
    return table


# --- the 3-D row ----------------------------------------------------------------------


def three_d_row(shafts: list, quick: bool, rows: list, save) -> dict:
    """The 3-D inversion of the 3-D records of the ``N_3D`` shortest defective
    shafts (full runs, when ``inverse.shaft3d`` exists), else a skipped row."""
    skip = {"name": "inverse_3d", "value": None, "unit": "s", "n": 0, "target": "-"}
    if quick:
        return {**skip, "met": "skipped: full runs only"}
    if N_3D <= 0:
        return {**skip, "met": "skipped: DSHAFT_INVERSE_BENCH_3D=0"}
    if importlib.util.find_spec("inverse.shaft3d") is None:
        return {**skip, "met": "skipped: inverse.shaft3d is not there (no 3-D "
                               "inversion)"}
    picks = sorted((s for s in shafts if not s.intact),
                   key=lambda s: s.length * s.diameter)[:N_3D]
    done = []
    for shaft in picks:
        done.append(invert_shaft(shaft, model="3d"))
        rows.append(done[-1])
        save()
    found = [score(r) for r in done]
    hits = sum(d["detected"] for s in found for d in s["defects"])
    total = sum(len(s["defects"]) for s in found)
    errors = [r["error"] for r in done if r.get("error")]
    return {**skip, "value": float(np.median([r["seconds"] for r in done])),
            "n": len(done),
            "met": f"{hits}/{total} defects detected on {', '.join(s.name for s in picks)}"
                   + (f"; errors: {'; '.join(errors)}" if errors else "")}


def sonic_echo_benchmark(quick: bool, rows_path=None) -> dict:
    """The section's result (module docstring)."""
    path = Path(rows_path) if rows_path else default_path(quick)
    shafts = chosen(synthetic.catalogue(), quick)
    meta = {"quick": quick, "catalogue_seed": 2026, "max_defects": MAX_DEFECTS,
            "noise": 0.02, "n_blows": 4, "shafts": [s.name for s in shafts]}
    rows: list = []
    t0 = time.perf_counter()
    for shaft in shafts:
        rows.append(invert_shaft(shaft))
        save_rows(path, rows, meta)
    table = summarise(rows)
    table.append(three_d_row(synthetic.catalogue(), quick, rows,
                             lambda: save_rows(path, rows, meta)))
    failed = [f"{r['name']} ({r['model']}): {r['error']}" for r in rows
              if r.get("error")]
    return {
        "method": f"{len(shafts)} shafts of synthetic.catalogue(2026), fine 1-D "
                  "records (2 cm pile_1d, 2 % noise, 4 blows, force dropped), "
                  f"invert(model='1d', max_defects={MAX_DEFECTS}) with prior_for; "
                  "detected = verdict 'defect' and a same-sign reported top within "
                  "max(0.05 L, 0.5 m); seconds include compilation; "
                  f"{time.perf_counter() - t0:.0f} s in all",
        "rows_file": str(path),
        "errors": "; ".join(failed) or "none",
        "rows": table,
    }


SECTIONS = [Section(key="inverse.sonic_echo",
                    title="Sonic-echo inversion: blind Class-A benchmark",
                    run=sonic_echo_benchmark)]
