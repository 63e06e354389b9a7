"""The TIP trial of ``dshaft bench`` (section ``inverse.tip``): thermal-wire
records of the synthetic catalogue inverted blind, scored against the truth, with
practice's linear rule (the report's ``linear_rule``) scored beside it.

Every shaft of ``tip_synthetic.catalogue(2026)`` (26: 8 intact controls, necks,
one-sided inclusions, bulges and one-sided bulges of 2-20 % area, 4 and 8 wires,
a third of the cages off-centre, the mix uncertain) is recorded at the
synthetic's 0.065 m with 0.1 C noise and inverted with ``prior_for``'s values,
the poured volume included (``tip_validation.invert_shaft``; seed: the shaft's
number). Quick runs (``chosen``) take the first intact shaft of each wire count
and, for each of ``QUICK_KINDS``, the first shaft of that kind and wire count with
a ``QUICK_CHANGE`` (4-10 %) area change: six shafts about the targets' sizes.

The table, for ours (``ours``) and the linear rule (``linear_rule``):

- ``detect_<bin>_<w>w``: the fraction of true anomalies detected, by area-change
  bin (``AREA_BINS``, the change rounded to a whole percent) and wire count; also
  by kind and over all. Detected: a reported anomaly of the same sign of area
  change whose depth range overlaps the true band widened by 0.3 m
  (``tip_validation.match_anomalies``);
- ``false_positive_rate``: intact shafts with any reported anomaly (target <=
  5 %); ``spurious_per_shaft``: reported anomalies matching no true one, per
  anomalous shaft;
- ``radius_rms``: the rms over shafts of each shaft's rms (over the record's
  depths) of the effective radius minus the truth's, mm (target < 10 mm);
  ``radius_rms_near``: the same over depths within 0.3 m of a true band;
- ``cover_error``: the mean over shafts of the mean over wires of |cover -
  truth|, mm; ``offset_error``: |cage offset - truth| (the (x, y) distance), mm;
- ``coverage_*``: the fraction of 90 % intervals holding the truth (the radius
  band at every depth, the cover per wire, the offset's x and y); the linear rule
  gives none (``-``);
- ``seconds_*``: wall time per inversion, compilation included (target < 600 s);
- the targets, ``target: ...`` rows with ``met`` / ``missed``: detection of
  ``POD_TARGET`` of the anomalies of at least 4 % with 8 wires and of 5 % with 4
  wires, radius error, false positives, ahead of the linear rule on every figure
  both methods have (detection rates, false positives, spurious anomalies,
  radius, cover and offset errors; ``note`` names those behind), and the time.

Per-shaft rows (the shaft, its truth, the prior's told values, the report's JSON,
or the error raised) are written after every shaft to ``rows_path`` (default
``$DSHAFT_TIP_BENCH_ROWS`` or ``out/inverse_bench/tip[_quick].json`` under the
working directory), so that an interrupted run keeps them; ``summarise(rows)``
recomputes the table from them without inverting again.

``python -m inverse.tip_bench [--quick] [--rows PATH] [--only T03,T07] [--resume]``
runs shafts and prints the table; ``--score PATH [PATH ...]`` prints the table of
saved rows only (several files: shafts run in separate processes, each with its
own ``--rows``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from dshaft.bench.registry import Section
from dshaft.errors import InputError
from inverse import tip_synthetic
from inverse.bench import load_rows, save_rows
from inverse.tip_validation import (
    NOISE,
    WINDOW_M,
    cover_errors,
    invert_shaft,
    match_anomalies,
    offset_errors,
    plain_truth,
    radius_errors,
)

ROWS_ENV = "DSHAFT_TIP_BENCH_ROWS"
CATALOGUE_SEED = 2026
AREA_BINS = ((2, 3), (4, 5), (6, 10), (11, 20))  # whole percent, inclusive
WIRES = (4, 8)
KINDS = ("neck", "inclusion", "bulge", "one_sided_bulge")
QUICK_KINDS = (("neck", 8), ("neck", 4), ("inclusion", 4), ("bulge", 8))
QUICK_CHANGE = (0.04, 0.10)
# Targets (issue 12): the smallest area change, %, detected with so many wires.
DETECT_TARGET = {8: 4, 4: 5}
POD_TARGET = 0.9  # "detect": at least this fraction of the anomalies that large
RADIUS_TARGET = 10.0  # mm
FALSE_POSITIVE_TARGET = 0.05
SECONDS_TARGET = 600.0


# --- the shafts -------------------------------------------------------------------


def kind(anomaly) -> str:
    """"neck", "bulge" (round the circumference), "inclusion" or
    "one_sided_bulge" (one-sided) of an ``Anomaly`` or a truth's anomaly dict."""
    get = anomaly.get if isinstance(anomaly, dict) else lambda k: getattr(anomaly, k)
    one_sided = get("angle") is not None
    if get("area_change") < 0:
        return "inclusion" if one_sided else "neck"
    return "one_sided_bulge" if one_sided else "bulge"


def percent(area_change: float) -> int:
    """|area_change| as a whole percent, halves up (0.035 -> 4)."""
    return math.floor(100.0 * abs(area_change) + 0.5 + 1e-9)


def area_bin(area_change: float) -> int | None:
    """The index of ``AREA_BINS`` holding ``percent(area_change)``, or None."""
    p = percent(area_change)
    for k, (lo, hi) in enumerate(AREA_BINS):
        if lo <= p <= hi:
            return k
    return None


def shaft_seed(shaft) -> int:
    """The seed of a catalogue shaft: its number (``T07`` -> 7)."""
    return int(shaft.name.lstrip("T"))


def chosen(shafts: list, quick: bool, only=None) -> list:
    """The shafts to run: all, or the quick ones (module docstring), or those
    named in ``only`` (names of ``shafts``), in catalogue order."""
    if only:
        names = {s.name for s in shafts}
        unknown = [n for n in only if n not in names]
        if unknown:
            raise InputError(f"only={unknown[0]!r} is not a catalogue shaft (valid: "
                             f"{', '.join(sorted(names))})")
        return [s for s in shafts if s.name in set(only)]
    if not quick:
        return list(shafts)
    lo, hi = QUICK_CHANGE
    keep = {next((s.name for s in shafts if s.intact and s.wires == wires), None)
            for wires in WIRES}
    keep |= {next((s.name for s in shafts if not s.intact and s.wires == wires
                   and kind(s.anomalies[0]) == want
                   and lo <= abs(s.anomalies[0].area_change) <= hi), None)
             for want, wires in QUICK_KINDS}
    return [s for s in shafts if s.name in keep]


def default_path(quick: bool) -> Path:
    """Where the per-shaft rows go unless told (module docstring)."""
    env = os.environ.get(ROWS_ENV)
    if env:
        return Path(env)
    return Path("out") / "inverse_bench" / f"tip{'_quick' if quick else ''}.json"


def run_shaft(shaft) -> dict:
    """One per-shaft row: record, invert, and what came out (or the error)."""
    seed = shaft_seed(shaft)
    row = {"name": shaft.name, "seed": seed, "wires": shaft.wires,
           "shaft": shaft.as_dict(), "truth": plain_truth(shaft)}
    t0 = time.perf_counter()
    try:
        _, prior, report = invert_shaft(shaft, seed)
    except Exception as exc:  # noqa: BLE001 - a failed shaft is a result
        row.update(verdict=None, error=f"{type(exc).__name__}: {exc}",
                   seconds=None, wall_seconds=time.perf_counter() - t0)
        return row
    row.update(verdict=report.verdict, seconds=float(report.seconds),
               wall_seconds=time.perf_counter() - t0, report=report.to_json(),
               prior={"pour_volume": float(prior["pour_volume"]),
                      "placement_temperature": prior["site"]["placement_temperature"],
                      "soil_temperature": prior["soil"].temperature})
    return row


# --- scoring --------------------------------------------------------------------


def score_answer(answer: dict, truth: dict) -> dict:
    """One method's answer (a report's JSON or its ``linear_rule``: anomalies,
    radius_profile, cover, cage_offset) scored against ``truth``
    (``plain_truth``): per true anomaly (kind, area change, bin, detected, errors
    of the match), the spurious count and the radius, cover and offset errors
    with their interval checks."""
    reported = answer["anomalies"]
    matches, spurious = match_anomalies(truth["anomalies"], reported, WINDOW_M)
    found = []
    for t, j in zip(truth["anomalies"], matches):
        d = {"kind": kind(t), "change": t["area_change"],
             "percent": percent(t["area_change"]), "bin": area_bin(t["area_change"]),
             "detected": j is not None}
        if j is not None:
            d["top_error"] = abs(reported[j]["top"]["value"] - t["top"])
            d["area_error"] = abs(reported[j]["area_change"]["value"]
                                  - t["area_change"])
        found.append(d)
    radius = radius_errors(answer["radius_profile"], truth, WINDOW_M)
    cover = cover_errors(answer["cover"], truth)
    offset = offset_errors(answer["cage_offset"], truth)
    return {"reported": len(reported), "spurious": len(spurious), "anomalies": found,
            "radius_rms": radius["rms"], "radius_rms_near": radius["rms_near"],
            "cover_error": cover["mean_abs"], "offset_error": offset["error"],
            "covered": {"radius": radius["covered"], "cover": cover["covered"],
                        "offset": offset["covered"]}}


def score(row: dict) -> dict:
    """One per-shaft row scored, ours (``ours``) and the linear rule's (None for
    a failed inversion)."""
    truth, report = row["truth"], row.get("report")
    out = {"name": row["name"], "wires": row["wires"], "intact": not truth["anomalies"],
           "off_centre": math.hypot(*truth["cage_offset"]) > 0.0,
           "verdict": row.get("verdict"), "seconds": row.get("seconds"),
           "failed": report is None, "ours": None, "linear_rule": None}
    if report is not None:
        out["ours"] = score_answer(report, truth)
        out["linear_rule"] = score_answer(report["linear_rule"], truth)
    return out


def _stat(fn):
    """A reducer: (``fn`` of the values that are not None, their count), or
    (None, 0) when there are none."""
    def reduce(values):
        values = [float(v) for v in values if v is not None]
        return (float(fn(values)), len(values)) if values else (None, 0)
    return reduce


_mean = _stat(np.mean)
_rms = _stat(lambda v: np.sqrt(np.mean(np.square(v))))


def _figure(name, scored, pick, unit="-", better=None, target="-", met=None,
            reduce=_mean, linear=True, scale=1.0):
    """A table row: ``pick(method's score, shaft's score)`` -> a list of values
    per shaft, pooled over shafts and reduced, for ours and the linear rule.
    ``better``: "higher" / "lower" (compared for the "ahead" target) or None."""
    cells, counts = {"linear_rule": None}, {}
    for method in ("ours", "linear_rule") if linear else ("ours",):
        values = [v for s in scored if s[method] is not None
                  for v in pick(s[method], s)]
        value, counts[method] = reduce(values)
        cells[method] = None if value is None else value * scale
    ok = "-" if met is None or cells["ours"] is None else (
        "yes" if met(cells["ours"]) else "no")
    return {"name": name, "ours": cells["ours"], "linear_rule": cells["linear_rule"],
            "unit": unit, "n": counts["ours"], "target": target, "met": ok, "better": better}


def _detection(scored, label, keep):
    return _figure(f"detect_{label}", scored,
                   lambda m, s: [d["detected"] for d in m["anomalies"] if keep(d, s)],
                   better="higher")


def _detection_rows(scored) -> list:
    rows = []
    for k, (lo, hi) in enumerate(AREA_BINS):
        for wires in WIRES:
            rows.append(_detection(scored, f"{lo}-{hi}%_{wires}w",
                                   lambda d, s, k=k, w=wires: d["bin"] == k
                                   and s["wires"] == w))
    for name in KINDS:
        rows.append(_detection(scored, name, lambda d, s, name=name: d["kind"] == name))
    rows.append(_detection(scored, "all", lambda d, s: True))
    return rows


def _error_rows(scored) -> list:
    mm = 1e3
    return [
        _figure("false_positive_rate", scored,
                lambda m, s: [m["reported"] > 0] if s["intact"] else [],
                better="lower", target=f"<= {FALSE_POSITIVE_TARGET:.0%}",
                met=lambda v: v <= FALSE_POSITIVE_TARGET),
        _figure("spurious_per_shaft", scored,
                lambda m, s: [] if s["intact"] else [m["spurious"]], better="lower"),
        _figure("top_error_median", scored,
                lambda m, s: [d.get("top_error") for d in m["anomalies"]], "m",
                better="lower", reduce=_stat(np.median)),
        _figure("area_error_median", scored,
                lambda m, s: [d.get("area_error") for d in m["anomalies"]],
                better="lower", reduce=_stat(np.median)),
        _figure("radius_rms", scored, lambda m, s: [m["radius_rms"]], "mm",
                better="lower", target=f"< {RADIUS_TARGET:g}",
                met=lambda v: v < RADIUS_TARGET, reduce=_rms, scale=mm),
        _figure("radius_rms_worst", scored, lambda m, s: [m["radius_rms"]], "mm",
                better="lower", reduce=_stat(max), scale=mm),
        _figure("radius_rms_near", scored, lambda m, s: [m["radius_rms_near"]], "mm",
                better="lower", reduce=_rms, scale=mm),
        _figure("cover_error", scored, lambda m, s: [m["cover_error"]], "mm",
                better="lower", scale=mm),
        _figure("offset_error", scored, lambda m, s: [m["offset_error"]], "mm",
                better="lower", scale=mm),
        _figure("offset_error_off_centre", scored,
                lambda m, s: [m["offset_error"]] if s["off_centre"] else [], "mm",
                better="lower", scale=mm),
    ]


def _other_rows(scored) -> list:
    rows = [_figure(f"coverage_{q}", scored, lambda m, s, q=q: m["covered"][q],
                    linear=False) for q in ("radius", "cover", "offset")]
    rows.append(_figure("inconclusive_rate_intact", scored,
                        lambda m, s: [s["verdict"] == "inconclusive"]
                        if s["intact"] else [], linear=False))
    for name, stat in (("seconds_median", np.median), ("seconds_max", max)):
        rows.append(_figure(name, scored, lambda m, s: [s["seconds"]], "s",
                            target=f"< {SECONDS_TARGET:g}" if name == "seconds_max"
                            else "-", met=(lambda v: v < SECONDS_TARGET)
                            if name == "seconds_max" else None,
                            reduce=_stat(stat), linear=False))
    failed = [s["failed"] for s in scored]
    rows.append({"name": "failed_inversions", "ours": float(sum(failed)),
                 "linear_rule": None, "unit": "-", "n": len(failed), "target": "0",
                 "met": "yes" if not any(failed) else "no", "better": None})
    return rows


def _target(name, figure, ok, target, note="") -> dict:
    """A target row from the figure it reads: ``ok(value)`` says met / missed."""
    value = figure["ours"]
    met = "-" if value is None else ("met" if ok(value) else "missed")
    return {"name": f"target: {name}", "ours": value, "linear_rule": None,
            "unit": figure["unit"], "n": figure["n"], "target": target, "met": met,
            "better": None, **({"note": note} if note else {})}


def _target_rows(scored, figures) -> list:
    """The issue's targets (module docstring) from the table's ``figures``."""
    out = []
    for wires, size in sorted(DETECT_TARGET.items(), reverse=True):
        row = _detection(scored, f">={size}%_{wires}w",
                         lambda d, s, w=wires, p=size: s["wires"] == w
                         and d["percent"] >= p)
        out.append(_target(f"detect {size} % with {wires} wires", row,
                           lambda v: v >= POD_TARGET, f">= {POD_TARGET:.0%}"))
    by = {r["name"]: r for r in figures}
    out.append(_target(f"radius error < {RADIUS_TARGET:g} mm", by["radius_rms"],
                       lambda v: v < RADIUS_TARGET, f"< {RADIUS_TARGET:g}"))
    out.append(_target(f"<= {FALSE_POSITIVE_TARGET * 100:g} % false positives",
                       by["false_positive_rate"],
                       lambda v: v <= FALSE_POSITIVE_TARGET,
                       f"<= {FALSE_POSITIVE_TARGET:.0%}"))
    compared = [r for r in figures if r["better"] and r["ours"] is not None
                and r["linear_rule"] is not None]
    behind = [r["name"] for r in compared if (
        r["ours"] < r["linear_rule"] if r["better"] == "higher"
        else r["ours"] > r["linear_rule"])]
    share = {"ours": (len(compared) - len(behind)) / len(compared) if compared
             else None, "unit": "-", "n": len(compared)}
    out.append(_target("ahead of the linear rule on every figure", share,
                       lambda v: not behind, "1 (not behind)",
                       "behind on: " + (", ".join(behind) or "none")))
    out.append(_target(f"< {SECONDS_TARGET / 60:g} min per inversion",
                       by["seconds_max"], lambda v: v < SECONDS_TARGET,
                       f"< {SECONDS_TARGET:g}"))
    return out


def summarise(rows: list) -> list:
    """The benchmark's table (module docstring) from per-shaft rows."""
    scored = [score(r) for r in rows]
    figures = _detection_rows(scored) + _error_rows(scored) + _other_rows(scored)
    table = figures + _target_rows(scored, figures)
    for r in table:
        r.pop("better")
    return table


# --- the run ----------------------------------------------------------------------


def tip_benchmark(quick: bool, rows_path=None, only=None, resume: bool = False,
                  progress=None) -> dict:
    """The section's result (module docstring). ``only``: shaft names to run;
    ``resume``: keep the rows already in ``rows_path`` (those without an error)
    and run only the rest; ``progress``: None or ``fn(row)`` after each shaft."""
    path = Path(rows_path) if rows_path else default_path(quick)
    shafts = chosen(tip_synthetic.catalogue(CATALOGUE_SEED), quick, only)
    rows = []
    if resume and path.exists():
        wanted = {s.name for s in shafts}
        rows = [r for r in load_rows(path) if r["name"] in wanted and not r.get("error")]
    done = {r["name"] for r in rows}
    meta = {"quick": quick, "catalogue_seed": CATALOGUE_SEED,
            "record_spacing": tip_synthetic.SPACING, "noise": NOISE,
            "window_m": WINDOW_M, "shafts": [s.name for s in shafts]}
    t0 = time.perf_counter()
    for shaft in shafts:
        if shaft.name in done:
            continue
        rows.append(run_shaft(shaft))
        save_rows(path, rows, meta)
        if progress is not None:
            progress(rows[-1])
    failed = [f"{r['name']}: {r['error']}" for r in rows if r.get("error")]
    return {
        "method": f"{len(shafts)} shafts of tip_synthetic.catalogue({CATALOGUE_SEED}), "
                  f"records at {tip_synthetic.SPACING} m (full 3-D, 24 sectors) with "
                  f"{NOISE} C noise, inverse.tip.invert with prior_for (pour volume "
                  "+-2 %); ours beside the linear rule; detected = a same-sign "
                  f"reported anomaly overlapping the true band +-{WINDOW_M} m; "
                  f"seconds include compilation; {time.perf_counter() - t0:.0f} s in "
                  "all",
        "rows_file": str(path),
        "errors": "; ".join(failed) or "none",
        "rows": summarise(rows),
    }


SECTIONS = [Section(key="inverse.tip",
                    title="TIP inversion: synthetic benchmark against the linear rule",
                    run=tip_benchmark)]


def _line(row: dict) -> str:
    if row.get("error"):
        return f"{row['name']}: failed: {row['error']}"
    rule = row["report"]["linear_rule"]["verdict"]
    return (f"{row['name']}: {row['verdict']} (linear rule: {rule}), "
            f"{row['seconds']:.0f} s inversion, {row['wall_seconds']:.0f} s with the "
            "record")


def main(argv=None) -> int:
    """``python -m inverse.tip_bench`` (module docstring); the exit status."""
    import jax

    from dshaft.bench.report import table

    parser = argparse.ArgumentParser(prog="python -m inverse.tip_bench",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--rows", help="the per-shaft rows' file (JSON)")
    parser.add_argument("--only", help="comma-separated shaft names, e.g. T03,T07")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows already in the file, run the rest")
    parser.add_argument("--score", nargs="+", metavar="PATH",
                        help="print the table of saved rows; runs nothing")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    try:
        if args.score:
            rows = [r for p in args.score for r in load_rows(p)]
            print(table(summarise(rows)))
            return 0
        only = [n.strip() for n in args.only.split(",")] if args.only else None
        result = tip_benchmark(args.quick, args.rows, only, args.resume,
                               progress=lambda row: print(_line(row), flush=True))
    except (InputError, OSError, json.JSONDecodeError) as exc:
        print(f"error: {exc}")
        return 2
    print(result["method"])
    print(f"rows: {result['rows_file']}; errors: {result['errors']}")
    print(table(result["rows"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
