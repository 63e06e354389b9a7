"""Validation cases of the inverse package for ``dshaft validate``: sonic-echo
(pulse-echo) head records of synthetic shafts inverted blind, the estimates
against the truth.

Every record is ``inverse.synthetic.record`` (the fine 1-D truth: ``pile_1d`` on
2 cm segments, 2 % coloured noise, 4 blows averaged, a fixed seed per shaft)
with the force dropped (a pulse-echo test does not measure it); every prior is
``synthetic.prior_for`` (the soil's Vs 25 % off, the bar speed known within
3500-4500 m/s). Each case has its own shaft, L / D 15-25, the pulse's c T / D at
least 4 (``check_design``):

- ``inverse_intact``: an intact shaft reported "intact" (1 if so, else 0).
- ``inverse_neck_depth``: one neck, ``|top - top_true| / L`` (tolerance 0.02);
  ``inverse_neck_area``: ``|area_ratio - area_ratio_true|`` (tolerance 0.1).
- ``inverse_length_unknown_speed``: an intact shaft whose as-built length is told
  4 % long and searched within +-10 % of it, the speed within +-12.5 %: the
  relative length error (tolerance 0.03). A head record fixes only the travel
  time 2L/c, so the note gives the travel time's error and whether the 90 %
  length interval holds the truth.
- ``inverse_two_defects``: a neck and a bulge, the fraction recovered (a reported
  defect of the right sign of area change within 0.05 L of the top, verdict
  "defect"); both are needed.
- ``inverse_bulge_vs_neck``: the kind reported at a bulge and at a neck (the
  fraction right; both are needed). The fast variant takes the neck of
  ``inverse_neck_depth``.
- ``inverse_coverage``: the fraction of 90 % intervals (length, wave speed, and
  top and area ratio of every detected defect: verdict "defect", a reported
  defect of the same sign within max(0.05 L, 0.5 m)) that hold the truth; full runs
  invert ten shafts of their own (window 0.85-0.95), the fast variant pools the
  other cases' inversions (a handful of intervals: window 0.75-1.0).

Inversions are cached per process (``inverted``), so that the producers share
them and the whole group runs each once. ``fast`` inverts with ``max_defects=2``
(full: 3). The scoring (``match_defects``, ``covered``, ``coverage_checks``) is
also the benchmark's (``inverse.bench``).

``PRODUCERS`` is registered with ``dshaft validate`` through the entry point
``inverse`` of the group ``dshaft.validation`` (pyproject.toml).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

import dshaft
from dshaft.validation.case import Case, Producer, make_case
from inverse import sonic_echo, synthetic
from inverse.prior import ShaftPrior

# A reported defect matches a true one within max(DEPTH_WINDOW L, MIN_WINDOW_M)
# of its top (the benchmark's detection rule).
DEPTH_WINDOW = 0.05
MIN_WINDOW_M = 0.5
SLENDERNESS = (15.0, 25.0)  # L / D of the validation shafts
PULSE_PER_DIAMETER = 4.0  # c T / D at least
# The length case: the as-built length told this much too long.
LENGTH_TOLD = 1.04

# --- scoring (shared with inverse.bench) -------------------------------------------


def field(obj, name):
    """``obj[name]`` for a dict (a saved report, a truth), else ``obj.name``."""
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


def sign(area_ratio: float) -> int:
    """+1 for a larger section (bulge), -1 for a smaller one (neck, inclusion,
    void, soft toe)."""
    return 1 if area_ratio > 1.0 else -1


def window(length: float) -> float:
    """The detection window, m: max(``DEPTH_WINDOW`` L, ``MIN_WINDOW_M``)."""
    return max(DEPTH_WINDOW * float(length), MIN_WINDOW_M)


def match_defects(truth: list, reported: list, tolerance: float,
                  same_sign: bool = True) -> list:
    """For each true defect (``top``, ``area_ratio`` numbers), the index of the
    reported defect matched to it, or None.

    A reported defect (``top``, ``area_ratio`` intervals ``{"value", ...}``) is a
    candidate when its top lies within ``tolerance`` m of the true top and, with
    ``same_sign``, its area change has the true one's sign. Pairs are taken
    closest first, each reported defect matching one true defect at most."""
    pairs = []
    for i, t in enumerate(truth):
        for j, r in enumerate(reported):
            gap = abs(r["top"]["value"] - field(t, "top"))
            if gap <= tolerance and (not same_sign or sign(
                    r["area_ratio"]["value"]) == sign(field(t, "area_ratio"))):
                pairs.append((gap, i, j))
    out, used = [None] * len(truth), set()
    for _, i, j in sorted(pairs):
        if out[i] is None and j not in used:
            out[i] = j
            used.add(j)
    return out


def covered(q: dict, truth: float) -> bool:
    """Whether the interval ``q`` (``{"low", "high"}``) holds ``truth``."""
    return bool(q["low"] <= truth <= q["high"])


def coverage_checks(shaft, report, matches: list) -> list[tuple[str, bool]]:
    """(quantity, whether its 90 % interval holds the truth) of one inversion:
    length and wave speed, then top and area ratio of each matched defect (a
    missed defect has no interval: detection counts it, not coverage).
    ``shaft``: a ``synthetic.Shaft`` or its ``as_dict``; ``report``: a ``Report``
    or its ``to_json``."""
    out = [("length", covered(field(report, "length"), field(shaft, "length"))),
           ("wave_speed", covered(field(report, "wave_speed"),
                                  field(shaft, "wave_speed")))]
    reported = field(report, "defects")
    for t, j in zip(field(shaft, "defects"), matches):
        if j is not None:
            for name in ("top", "area_ratio"):
                out.append((name, covered(reported[j][name], field(t, name))))
    return out


# --- the shafts -------------------------------------------------------------------


def check_design(shaft: synthetic.Shaft) -> synthetic.Shaft:
    """``shaft`` when L / D lies in ``SLENDERNESS`` and c T / D >= 4 (1-D
    theory holds), else ValueError (a mistake in this module)."""
    slender = shaft.length / shaft.diameter
    pulse = shaft.wave_speed * shaft.pulse_width / shaft.diameter
    if not (SLENDERNESS[0] <= slender <= SLENDERNESS[1]
            and pulse >= PULSE_PER_DIAMETER):
        raise ValueError(f"validation shaft {shaft.name}: L/D = {slender:.1f}, "
                         f"cT/D = {pulse:.2f}")
    return shaft


def _soil(*layers):
    """Soil layers from (bottom m, Vs m/s) pairs, the first from the head."""
    tops = [0.0] + [b for b, _ in layers[:-1]]
    return tuple(dshaft.SoilLayer(t, b, v) for t, (b, v) in zip(tops, layers))


SHAFTS = {s.name: check_design(s) for s in (
    synthetic.Shaft("V-intact", 13.5, 0.75, 4100.0, soil=_soil((6.0, 180.0),
                                                                (24.0, 260.0)),
                    pulse_width=0.8e-3),
    synthetic.Shaft("V-neck", 12.0, 0.6, 3900.0, soil=_soil((22.0, 220.0)),
                    defects=(dshaft.Defect("neck", 5.2, 1.0, 0.7),),
                    pulse_width=0.7e-3),
    synthetic.Shaft("V-length", 14.0, 0.7, 3700.0, soil=_soil((5.0, 150.0),
                                                              (24.0, 300.0)),
                    pulse_width=0.8e-3),
    synthetic.Shaft("V-pair", 16.0, 0.8, 4000.0, soil=_soil((26.0, 240.0)),
                    defects=(dshaft.Defect("neck", 4.0, 1.0, 0.65),
                             dshaft.Defect("bulge", 9.5, 1.2, 1.35)),
                    pulse_width=0.85e-3),
    synthetic.Shaft("V-bulge", 11.0, 0.6, 4200.0, soil=_soil((4.0, 160.0),
                                                             (21.0, 280.0)),
                    defects=(dshaft.Defect("bulge", 4.5, 1.0, 1.3),),
                    pulse_width=0.65e-3),
    synthetic.Shaft("V-neck2", 15.0, 0.75, 3800.0, soil=_soil((25.0, 200.0)),
                    defects=(dshaft.Defect("neck", 7.0, 1.2, 0.75),),
                    pulse_width=0.8e-3),
)}


def coverage_shafts(n: int = 10, seed: int = 31) -> list[synthetic.Shaft]:
    """``n`` seeded shafts for the full coverage case: intact, neck and bulge in
    turn, L / D 15-25, D 0.6-0.9 m, c 3600-4400 m/s, c T / D 4.2 (at least
    0.6 ms), one soil layer of Vs 150-350 m/s; defects 0.8-1.5 m thick, 20-35 %
    area change, the top 1.5 m below the head to 2.5 m above the toe."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        diameter = float(rng.choice((0.6, 0.75, 0.9)))
        length = round(float(rng.uniform(15.2, 24.8)) * diameter, 1)
        speed = round(float(rng.uniform(3600.0, 4400.0)), -1)
        width = max(0.6e-3, math.ceil(4.2 * diameter / speed * 1e5) * 1e-5)
        soil = _soil((length + 10.0, round(float(rng.uniform(150.0, 350.0)))))
        defects = ()
        if k % 3:
            change = round(float(rng.uniform(0.2, 0.35)), 2)
            ratio = 1.0 - change if k % 3 == 1 else 1.0 + change
            thickness = round(float(rng.uniform(0.8, 1.5)), 1)
            top = round(float(rng.uniform(1.5, length - 2.5 - thickness)), 1)
            defects = (dshaft.Defect("neck" if ratio < 1 else "bulge", top,
                                     thickness, ratio),)
        out.append(check_design(synthetic.Shaft(
            f"V-cov{k + 1:02d}", length, diameter, speed, soil=soil,
            defects=defects, pulse_width=round(width, 5))))
    return out


# --- inversions -------------------------------------------------------------------


class Inversion(NamedTuple):
    """One validation shaft, the prior it was inverted with and the report."""

    shaft: synthetic.Shaft
    prior: ShaftPrior
    report: object  # inverse.report.Report


def _prior(shaft: synthetic.Shaft, seed: int) -> ShaftPrior:
    """``prior_for``; the length case's as-built length told ``LENGTH_TOLD`` too
    long, searched within +-10 % of it."""
    kwargs = synthetic.prior_for(shaft, seed)
    if shaft.name == "V-length":
        told = round(LENGTH_TOLD * shaft.length, 2)
        kwargs.update(length=told, length_range=(0.9 * told, 1.1 * told))
    return ShaftPrior(**kwargs)


@functools.cache
def inverted(name: str, fast: bool) -> Inversion:
    """The inversion of the validation shaft ``name`` (``SHAFTS`` or a
    ``coverage_shafts`` name), once per process."""
    shafts = {**SHAFTS, **{s.name: s for s in coverage_shafts()}}
    shaft = shafts[name]
    seed = 100 + sorted(shafts).index(name)
    record = dataclasses.replace(synthetic.record(shaft, seed=seed), force=None)
    prior = _prior(shaft, seed)
    report = sonic_echo.invert(record, prior, model="1d",
                               max_defects=2 if fast else 3, seed=seed)
    return Inversion(shaft, prior, report)


def describe(shaft: synthetic.Shaft) -> str:
    """The truth in a line."""
    defects = "; ".join(f"{d.kind} top {d.top:g} m, {d.thickness:g} m thick, area "
                        f"ratio {d.area_ratio:g}" for d in shaft.defects) or "intact"
    return (f"{shaft.name}: L {shaft.length:g} m, D {shaft.diameter:g} m, c "
            f"{shaft.wave_speed:g} m/s, T {shaft.pulse_width * 1e3:.2f} ms, "
            f"{defects}")


def _fmt(q: dict, digits: int = 2) -> str:
    return f"{q['value']:.{digits}f} [{q['low']:.{digits}f}, {q['high']:.{digits}f}]"


def estimate(report) -> str:
    """The report in a line: verdict, length, speed and each defect (intervals)."""
    defects = "; ".join(f"{d['kind']} top {_fmt(d['top'])} m, area ratio "
                        f"{_fmt(d['area_ratio'])}" for d in report.defects)
    return (f"verdict {report.verdict}; length {_fmt(report.length)} m, c "
            f"{_fmt(report.wave_speed, 0)} m/s" + (f"; {defects}" if defects else "")
            + f"; {report.seconds:.0f} s")


def _note(inv: Inversion, extra: str = "") -> str:
    said = [n for n in inv.report.notes if not n.startswith(("noise model",
                                                              "residual correlation"))]
    return (f"truth {describe(inv.shaft)} | estimate {estimate(inv.report)}"
            + "".join(f" | report: {n}" for n in said)
            + (f" | {extra}" if extra else ""))


# --- the cases --------------------------------------------------------------------


def intact_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """An intact shaft reported intact."""
    inv = inverted("V-intact", fast)
    value = float(inv.report.verdict == "intact")
    return [make_case("inverse_intact", value, 1.0, "-", 0.0, note=_note(inv))]


def neck_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """One neck: its top over L and its area ratio."""
    inv = inverted("V-neck", fast)
    (truth,) = inv.shaft.defects
    (j,) = match_defects([truth], inv.report.defects, math.inf)
    if j is None:
        top_error = area_error = math.nan
        extra = "no neck reported"
    else:
        d = inv.report.defects[j]
        top_error = abs(d["top"]["value"] - truth.top) / inv.shaft.length
        area_error = abs(d["area_ratio"]["value"] - truth.area_ratio)
        extra = f"the reported neck nearest the truth: top {_fmt(d['top'])} m"
    return [make_case("inverse_neck_depth", top_error, 0.0, "L", 0.02,
                      note=_note(inv, extra)),
            make_case("inverse_neck_area", area_error, 0.0, "-", 0.1,
                      note=_note(inv, extra))]


def length_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The length with the speed unknown within +-12.5 %, the as-built length
    told 4 % long and searched within +-10 %."""
    inv = inverted("V-length", fast)
    r, s = inv.report, inv.shaft
    error = abs(r.length["value"] - s.length) / s.length
    travel = 2.0 * r.length["value"] / r.wave_speed["value"]
    travel_true = 2.0 * s.length / s.wave_speed
    extra = (f"told length {inv.prior.length:g} m within "
             f"{inv.prior.length_range[0]:.2f}-{inv.prior.length_range[1]:.2f} m, c "
             f"within {inv.prior.wave_speed_range[0]:g}-"
             f"{inv.prior.wave_speed_range[1]:g} m/s; 90 % length interval "
             f"{'holds' if covered(r.length, s.length) else 'misses'} the truth; "
             f"2L/c {travel * 1e3:.3f} ms against {travel_true * 1e3:.3f} ms "
             f"(error {abs(travel / travel_true - 1.0):.2%})")
    return [make_case("inverse_length_unknown_speed", error, 0.0, "-", 0.03,
                      note=_note(inv, extra))]


def two_defects_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """A neck and a bulge: the fraction recovered (right sign, within 0.05 L,
    verdict "defect")."""
    inv = inverted("V-pair", fast)
    matches = match_defects(list(inv.shaft.defects), inv.report.defects,
                            DEPTH_WINDOW * inv.shaft.length)
    found = sum(j is not None for j in matches) if inv.report.verdict == "defect" else 0
    value = found / len(matches)
    return [make_case("inverse_two_defects", value, 1.0, "-", 0.0,
                      note=_note(inv, f"{found} of {len(matches)} recovered"))]


def bulge_vs_neck_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The kind reported at a bulge and at a neck (fast: ``V-neck``'s neck)."""
    right, notes = 0, []
    for name, kind in (("V-bulge", "bulge"), ("V-neck" if fast else "V-neck2", "neck")):
        inv = inverted(name, fast)
        (j,) = match_defects(list(inv.shaft.defects), inv.report.defects,
                             window(inv.shaft.length), same_sign=False)
        got = inv.report.defects[j]["kind"] if j is not None else "nothing"
        right += got == kind
        notes.append(f"{kind}: reported {got} | {_note(inv)}")
    return [make_case("inverse_bulge_vs_neck", right / 2.0, 1.0, "-", 0.0,
                      note=" || ".join(notes))]


def coverage_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The fraction of 90 % intervals holding the truth (module docstring)."""
    names = (["V-intact", "V-neck", "V-length", "V-pair", "V-bulge"] if fast
             else [s.name for s in coverage_shafts()])
    checks, misses = [], []
    for name in names:
        inv = inverted(name, fast)
        matches = match_defects(list(inv.shaft.defects), inv.report.defects,
                                window(inv.shaft.length))
        if inv.report.verdict != "defect":  # only a detected defect's intervals
            matches = [None] * len(matches)
        for quantity, ok in coverage_checks(inv.shaft, inv.report, matches):
            checks.append(ok)
            if not ok:
                misses.append(f"{name} {quantity}")
    value = float(np.mean(checks))
    lo, hi = (0.75, 1.0) if fast else (0.85, 0.95)
    note = (f"{sum(checks)} of {len(checks)} intervals over {len(names)} shafts "
            f"({', '.join(names)}); window {lo}-{hi}"
            + (" (fast: a handful of intervals pooled from the other cases; the "
               "full run inverts ten shafts of its own)" if fast else "")
            + f"; missed: {', '.join(misses) or 'none'}")
    return [make_case("inverse_coverage", value, 0.9, "-", max(0.9 - lo, hi - 0.9) / 0.9,
                      passed=lo <= value <= hi, note=note)]


PRODUCERS = [
    Producer(("inverse_intact",), intact_case),
    Producer(("inverse_neck_depth", "inverse_neck_area"), neck_cases),
    Producer(("inverse_length_unknown_speed",), length_case),
    Producer(("inverse_two_defects",), two_defects_case),
    Producer(("inverse_bulge_vs_neck",), bulge_vs_neck_case),
    Producer(("inverse_coverage",), coverage_case),
]
