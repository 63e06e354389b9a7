"""Validation cases of thermal integrity profiling (TIP, ASTM D7949) for ``dshaft
validate``: synthetic thermal-wire records inverted blind, the estimates against
the truth.

Every record is ``tip_synthetic.record`` (the full-3-D curing model at the
synthetic's finer ``SPACING`` of 0.065 m, 24 radius sectors, more soil round the
shaft than the inversion models, ``NOISE`` = 0.1 C Gaussian reading noise, a
fixed seed per shaft); every inversion is ``inverse.tip.invert`` at its own 0.1 m
spacing, told what ``tip_synthetic.prior_for`` says an engineer knows (design
length, diameter and mix, cage diameter and wire angles, the poured volume to
+-2 %, placement and ground temperatures to +-1 C, when the wires were read).

- ``tip_neck``: a 10 % neck 1 m thick; ``|top - top_true|`` m (tolerance
  ``TOP_TOLERANCE``). The case fails when no negative anomaly is reported near it
  (``match_anomalies``: same sign, depth ranges overlapping within ``WINDOW_M``).
  ``tip_neck_area``: ``|area_change - area_change_true|`` (tolerance
  ``AREA_TOLERANCE``). The notes give the 90 % intervals, whether they hold the
  truth, and the linear rule's figures.
- ``tip_cage_offset``: a cage 50 mm off the axis; ``|offset - offset_true|`` m, the
  distance between the (x, y) estimate and the truth (tolerance
  ``OFFSET_TOLERANCE``); the linear rule's figure in the note.
- ``tip_intact``: an intact shaft; 1 if the verdict is "intact", else 0.

Full runs invert the 1.2 m x 10 m ``tip_synthetic.EXAMPLES``; the fast variant
(``dshaft validate --fast``) the same shafts shortened to ``FAST_LENGTH``
(6 m, the neck moved to mid-length: ``validation_shafts``), with the same checks.
Each inversion runs once per process (``inverted``): the fast neck's record took
45 s and its inversion (8 Levenberg-Marquardt steps) 1100 s on the two shared
cores, under other load. The inversion computes in float64 whatever the
validation's working dtype (``inverse.tip_model``).

The scoring (``match_anomalies``, ``radius_errors``, ``cover_errors``,
``offset_errors``) is also the benchmark's (``inverse.tip_bench``).

``PRODUCERS`` is registered with ``dshaft validate`` through the entry point
``inverse_tip`` of the group ``dshaft.validation`` (pyproject.toml).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from dshaft.validation.case import Case, Producer, make_case
from inverse import tip_synthetic
from inverse.prior import ShaftPrior
from inverse.tip import Cage, invert

# A reported anomaly matches a true one of the same sign of area change when
# their depth ranges overlap once the true one is widened by this, m (about one
# sensor spacing, ``tip_synthetic.EVERY``: a band is seen to a reading).
WINDOW_M = 0.3
TOP_TOLERANCE = 0.3  # m, tip_neck
AREA_TOLERANCE = 0.03  # absolute, tip_neck_area
OFFSET_TOLERANCE = 0.015  # m, tip_cage_offset
NOISE = tip_synthetic.NOISE  # C
FAST_LENGTH = 6.0  # m
# The prior's errors are drawn from another stream than the record's noise.
PRIOR_SEED = 1000


# --- scoring (shared with inverse.tip_bench) -------------------------------------


def sign(area_change: float) -> int:
    """+1 for a larger section (bulge), -1 for a smaller one (neck, inclusion)."""
    return 1 if area_change > 0.0 else -1


def _value(q) -> float:
    """A report's number: ``q["value"]`` of an interval, else ``q`` itself."""
    return float(q["value"] if isinstance(q, dict) else q)


def overlaps(true: dict, reported: dict, window: float = WINDOW_M) -> bool:
    """Whether ``reported`` (``top``, ``thickness``, ``area_change`` intervals) is
    of the sign of ``true`` (``top``, ``thickness``, ``area_change`` numbers) and
    its depth range meets ``[top - window, top + thickness + window]``."""
    if sign(_value(reported["area_change"])) != sign(true["area_change"]):
        return False
    top, bottom = _value(reported["top"]), _value(reported["top"]) + _value(
        reported["thickness"])
    return (top <= true["top"] + true["thickness"] + window
            and bottom >= true["top"] - window)


def match_anomalies(truth: list, reported: list,
                    window: float = WINDOW_M) -> tuple[list, list]:
    """(per true anomaly the index of its match or None, the indices of the
    spurious reported anomalies).

    A true anomaly's match is the overlapping reported one (``overlaps``) whose
    centre is nearest its centre; a reported anomaly is spurious when it overlaps
    no true one (one split in two is two matches, not a false alarm)."""
    def centre(a):
        return _value(a["top"]) + 0.5 * _value(a["thickness"])

    matches = []
    for t in truth:
        near = [(abs(centre(r) - centre(t)), j) for j, r in enumerate(reported)
                if overlaps(t, r, window)]
        matches.append(min(near)[1] if near else None)
    spurious = [j for j, r in enumerate(reported)
                if not any(overlaps(t, r, window) for t in truth)]
    return matches, spurious


def covered(q: dict, truth: float) -> bool:
    """Whether the interval ``q`` (``{"low", "high"}``) holds ``truth``."""
    return bool(q["low"] <= truth <= q["high"])


def near_anomalies(depth, anomalies: list, window: float = WINDOW_M) -> np.ndarray:
    """(n,) bool: the depths (m) within ``window`` of a true anomaly's band."""
    depth = np.asarray(depth, float)
    near = np.zeros(depth.shape, bool)
    for a in anomalies:
        near |= ((depth >= a["top"] - window)
                 & (depth <= a["top"] + a["thickness"] + window))
    return near


def radius_errors(profile: dict, truth: dict, window: float = WINDOW_M) -> dict:
    """The effective radius of a ``radius_profile`` (``depth``, ``radius``,
    ``low``, ``high`` lists, m) against the truth's (``depth``,
    ``effective_radius``, m, interpolated linearly to the profile's depths):
    {"rms": m over every depth, "rms_near": m over the depths ``near_anomalies``
    (None without), "covered": (n,) bool, the band holding the truth}."""
    depth = np.asarray(profile["depth"], float)
    true = np.interp(depth, np.asarray(truth["depth"], float),
                     np.asarray(truth["effective_radius"], float))
    error = np.asarray(profile["radius"], float) - true
    near = near_anomalies(depth, truth["anomalies"], window)
    ok = ((np.asarray(profile["low"], float) <= true)
          & (true <= np.asarray(profile["high"], float)))
    return {"rms": float(np.sqrt(np.mean(error**2))),
            "rms_near": float(np.sqrt(np.mean(error[near]**2))) if near.any() else None,
            "covered": [bool(v) for v in ok]}


def cover_errors(cover: list, truth: dict) -> dict:
    """A report's ``cover`` (per wire ``{"value", "low", "high"}``, m, in wire
    order) against the truth's ``cover`` (per wire, m): {"mean_abs": m, the mean
    over wires of |cover - truth|, "covered": per wire}."""
    true = np.asarray(truth["cover"], float)
    if len(cover) != len(true):
        raise ValueError(f"{len(cover)} covers reported for {len(true)} wires")
    value = np.array([c["value"] for c in cover], float)
    return {"mean_abs": float(np.mean(np.abs(value - true))),
            "covered": [covered(c, t) for c, t in zip(cover, true)]}


def offset_errors(offset: dict, truth: dict) -> dict:
    """A report's ``cage_offset`` (``x``, ``y`` intervals, m) against the truth's
    ``cage_offset`` (dx, dy) m: {"error": m, the distance between the two points,
    "covered": [x's interval holds dx, y's holds dy]} (the magnitude's interval is
    not checked: it cannot hold the 0 of a centred cage)."""
    dx, dy = (float(v) for v in truth["cage_offset"])
    return {"error": math.hypot(_value(offset["x"]) - dx, _value(offset["y"]) - dy),
            "covered": [covered(offset["x"], dx), covered(offset["y"], dy)]}


def plain_truth(shaft: tip_synthetic.TipShaft) -> dict:
    """``tip_synthetic.truth(shaft)``'s scored part as JSON values: depth (n,) m,
    effective_radius (n,) m, cover (wires,) m, cage_offset (dx, dy) m,
    pour_volume m^3, anomalies [{top, thickness, area_change, angle}]."""
    t = tip_synthetic.truth(shaft)
    return {"depth": [float(v) for v in t["depth"]],
            "effective_radius": [float(v) for v in t["effective_radius"]],
            "cover": [float(v) for v in t["cover"]],
            "cage_offset": [float(v) for v in t["cage_offset"]],
            "pour_volume": float(t["pour_volume"]),
            "anomalies": [dict(a) for a in t["anomalies"]]}


# --- inversions -----------------------------------------------------------------


def invert_shaft(shaft: tip_synthetic.TipShaft, seed: int, **options):
    """(record, prior, report): ``shaft``'s record at ``tip_synthetic.SPACING``
    with ``NOISE`` (``seed``), inverted with ``prior_for(shaft, PRIOR_SEED +
    seed)``'s values, the poured volume included; ``options`` go to ``invert``."""
    record = tip_synthetic.record(shaft, spacing=tip_synthetic.SPACING, noise=NOISE,
                                  seed=seed)
    prior = tip_synthetic.prior_for(shaft, PRIOR_SEED + seed)
    report = invert(record, shaft=ShaftPrior(**prior["shaft"]), mix=prior["mix"],
                    soil=prior["soil"], cage=Cage(**prior["cage"]), site=prior["site"],
                    pour_volume=prior["pour_volume"], time_h=prior["time_h"],
                    seed=seed, **options)
    return record, prior, report


def validation_shafts(fast: bool) -> dict:
    """{case shaft: ``TipShaft``}: the ``EXAMPLES`` (1.2 m x 10 m), or, ``fast``,
    the same ``FAST_LENGTH`` long with the neck's 1 m band from 2.5 m (mid-length,
    clear of the head's and the toe's heat loss)."""
    ex = tip_synthetic.EXAMPLES
    names = ("tip_intact", "tip_neck", "tip_cage_offset")
    if not fast:
        return {k: ex[k] for k in names}
    (neck,) = ex["tip_neck"].anomalies
    shafts = {k: dataclasses.replace(ex[k], name=f"{k}_fast", length=FAST_LENGTH)
              for k in names}
    shafts["tip_neck"] = dataclasses.replace(
        shafts["tip_neck"], anomalies=(dataclasses.replace(neck, top=2.5),))
    return shafts


SEEDS = {"tip_intact": 1, "tip_neck": 2, "tip_cage_offset": 3}


class Inversion(NamedTuple):
    """One validation shaft, its truth (``plain_truth``), the prior and report."""

    shaft: tip_synthetic.TipShaft
    truth: dict
    prior: dict
    report: object  # inverse.report.TipReport


@functools.cache
def inverted(name: str, fast: bool) -> Inversion:
    """The inversion of the validation shaft ``name`` (a ``SEEDS`` key), once per
    process."""
    shaft = validation_shafts(fast)[name]
    _, prior, report = invert_shaft(shaft, SEEDS[name])
    return Inversion(shaft, plain_truth(shaft), prior, report)


def _plot(inv: Inversion, plots: Path | None) -> None:
    if plots is not None:
        from inverse.tip_plots import plot_tip_report

        plot_tip_report(inv.report, Path(plots) / inv.shaft.name,
                        inv.shaft.diameter, inv.shaft.cage_diameter)


def _fmt(q: dict, scale: float = 1.0, digits: int = 3) -> str:
    return (f"{q['value'] * scale:.{digits}f} [{q['low'] * scale:.{digits}f}, "
            f"{q['high'] * scale:.{digits}f}]")


def describe(shaft: tip_synthetic.TipShaft) -> str:
    """The truth in a line."""
    bands = "; ".join(f"{a.area_change:+.1%} area from {a.top:g} m, {a.thickness:g} m"
                      + (f", at {a.angle:g} deg" if a.one_sided else "")
                      for a in shaft.anomalies) or "intact"
    return (f"{shaft.name}: {shaft.diameter:g} m x {shaft.length:g} m, {shaft.wires} "
            f"wires, cage offset ({shaft.cage_offset[0] * 1e3:.0f}, "
            f"{shaft.cage_offset[1] * 1e3:.0f}) mm, {bands}")


def estimate(report) -> str:
    """The report in a line: verdict, anomalies with intervals, misfit, time."""
    found = "; ".join(f"{a['area_change']['value']:+.1%} "
                      f"[{a['area_change']['low']:+.1%}, {a['area_change']['high']:+.1%}]"
                      f" area, top {_fmt(a['top'], digits=2)} m" for a in report.anomalies)
    return (f"verdict {report.verdict}" + (f"; {found}" if found else "")
            + f"; misfit {report.misfit:.3f} C; {report.seconds:.0f} s")


def _rule(report) -> str:
    rule = report.linear_rule
    found = "; ".join(f"{a['area_change']['value']:+.1%} area, top "
                      f"{a['top']['value']:.2f} m" for a in rule["anomalies"])
    return f"linear rule: {rule['verdict']}" + (f"; {found}" if found else "")


def _note(inv: Inversion, extra: str = "") -> str:
    return (f"truth {describe(inv.shaft)} | estimate {estimate(inv.report)} | "
            f"{_rule(inv.report)}" + (f" | {extra}" if extra else ""))


# --- the cases ------------------------------------------------------------------


def neck_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The 10 % neck: the depth of its top and its area change (module docstring)."""
    inv = inverted("tip_neck", fast)
    _plot(inv, plots)
    (true,) = inv.truth["anomalies"]
    (j,), _ = match_anomalies([true], inv.report.anomalies)
    (k,), _ = match_anomalies([true], inv.report.linear_rule["anomalies"])
    if j is None:
        top_error = area_error = math.nan
        extra = f"no negative anomaly reported within {WINDOW_M} m of the neck"
    else:
        a = inv.report.anomalies[j]
        top_error = abs(a["top"]["value"] - true["top"])
        area_error = abs(a["area_change"]["value"] - true["area_change"])
        extra = (f"the match: top {_fmt(a['top'], digits=2)} m (90 % interval "
                 f"{'holds' if covered(a['top'], true['top']) else 'misses'} "
                 f"{true['top']:g}), area change {_fmt(a['area_change'])} ("
                 f"{'holds' if covered(a['area_change'], true['area_change']) else 'misses'}"
                 f" {true['area_change']:g}), thickness {_fmt(a['thickness'], digits=2)}"
                 f" m (truth {true['thickness']:g})")
    if k is None:
        extra += "; the linear rule reports no neck there"
    else:
        b = inv.report.linear_rule["anomalies"][k]
        extra += (f"; linear rule: top error {abs(b['top']['value'] - true['top']):.2f}"
                  f" m, area error "
                  f"{abs(b['area_change']['value'] - true['area_change']):.3f}")
    note = _note(inv, extra)
    return [make_case("tip_neck", top_error, 0.0, "m", TOP_TOLERANCE, note=note),
            make_case("tip_neck_area", area_error, 0.0, "-", AREA_TOLERANCE, note=note)]


def cage_offset_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """A cage 50 mm off-centre: the distance between the estimated and the true
    offset, m."""
    inv = inverted("tip_cage_offset", fast)
    _plot(inv, plots)
    ours = offset_errors(inv.report.cage_offset, inv.truth)
    rule = offset_errors(inv.report.linear_rule["cage_offset"], inv.truth)
    off = inv.report.cage_offset
    dx, dy = inv.truth["cage_offset"]
    extra = (f"offset x {_fmt(off['x'], 1e3, 1)} mm (truth {dx * 1e3:.1f}, "
             f"{'held' if ours['covered'][0] else 'missed'}), y "
             f"{_fmt(off['y'], 1e3, 1)} mm (truth {dy * 1e3:.1f}, "
             f"{'held' if ours['covered'][1] else 'missed'}), magnitude "
             f"{_fmt(off['magnitude'], 1e3, 1)} mm; the linear rule's error "
             f"{rule['error'] * 1e3:.1f} mm against ours {ours['error'] * 1e3:.1f} mm")
    return [make_case("tip_cage_offset", ours["error"], 0.0, "m", OFFSET_TOLERANCE,
                      note=_note(inv, extra))]


def intact_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """An intact shaft reported "intact" (1 if so, else 0)."""
    inv = inverted("tip_intact", fast)
    _plot(inv, plots)
    radius = radius_errors(inv.report.radius_profile, inv.truth)
    extra = (f"summary: {inv.report.summary}; effective radius rms error "
             f"{radius['rms'] * 1e3:.1f} mm, band holds the truth at "
             f"{np.mean(radius['covered']):.0%} of depths")
    value = float(inv.report.verdict == "intact")
    return [make_case("tip_intact", value, 1.0, "-", 0.0, note=_note(inv, extra))]


PRODUCERS = [
    Producer(("tip_neck", "tip_neck_area"), neck_cases),
    Producer(("tip_cage_offset",), cage_offset_case),
    Producer(("tip_intact",), intact_case),
]
