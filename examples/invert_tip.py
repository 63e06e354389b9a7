"""Thermal integrity profiling, inverse: find a neck in a curing shaft from its
thermal wires.

``examples/records/tip_neck.csv`` is a synthetic TIP record (four wires on the cage,
a sensor every 0.3 m, read 24 h after the pour, 0.1 C noise) of a 1.2 m x 10 m
shaft with a 10 % neck 1 m thick from 4 m; its ``.truth.json`` holds the shaft it
was made from (``inverse.tip_synthetic``: the full-3-D curing model at a finer
spacing than the inversion's). Without that file the script makes the same record
first (about a minute on two cores). The inversion is told
what a site engineer knows (``tip_synthetic.prior_for``): the design length,
diameter and mix, the cage's diameter and wire angles, the poured volume from the
truck tickets, the placement and ground temperatures to a degree, and when the
wires were read. It prints the report (ours beside practice's linear rule), then
compares both with the truth.

Writes, into OUTPUT_DIR (default ``out/invert_tip/``): ``radius.png``,
``sectors.png``, ``temperatures.png``, ``cross_section.png``
(``inverse.tip_plots``) and ``report.h5``.

Run: ``python examples/invert_tip.py [OUTPUT_DIR] [--fast]`` (the inversion took
21 minutes on two shared cores). ``--fast`` makes a short 5 m record at a coarse
spacing and inverts it coarsely (under 3 minutes), for a quick look at the whole
path. From the shell (the record's truth file gives the numbers):
``dshaft invert tip examples/records/tip_neck.csv --length 10 --diameter 1.2
--cage-diameter 1.05 --wire-angles 0,90,180,270 --plots OUTPUT_DIR``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from inverse import ShaftPrior, load_tip
from inverse import tip_synthetic as synthetic
from inverse.tip import Cage, invert
from inverse.tip_plots import plot_tip_report

RECORD = Path(__file__).resolve().parent / "records" / "tip_neck.csv"
# The shipped record's shaft (remade when the file is absent), and the --fast one.
NECK = synthetic.EXAMPLES["tip_neck"]
FAST = synthetic.TipShaft(
    name="tip_neck_fast", length=5.0, diameter=0.9, cage_diameter=0.75,
    anomalies=(synthetic.Anomaly(top=2.2, thickness=0.8, area_change=-0.15),))
FAST_SPACING = (0.1, 0.15)  # the record's and the inversion's, m
FAST_ITERATIONS = 6


def the_record(fast: bool):
    """(TipRecord, TipShaft truth, inversion spacing m, iterations)."""
    if not fast and RECORD.exists():
        shaft, _ = synthetic.read_truth(RECORD)
        return load_tip(RECORD), shaft, 0.1, 12
    shaft = FAST if fast else NECK
    spacing = FAST_SPACING[0] if fast else synthetic.SPACING
    print(f"making the record of {shaft.name} (full 3-D at {spacing} m) ...")
    start = time.perf_counter()
    record = synthetic.record(shaft, spacing=spacing, seed=1)
    print(f"  {time.perf_counter() - start:.0f} s")
    return (record, shaft, FAST_SPACING[1], FAST_ITERATIONS) if fast else (
        record, shaft, 0.1, 12)


def compare(report, shaft) -> None:
    """Each true number beside ours (with whether our interval holds it) and the
    linear rule's."""
    truth = synthetic.truth(shaft)
    rule = report.linear_rule

    def row(name, true, ours, theirs, unit, scale=1.0):
        inside = "yes" if ours["low"] <= true <= ours["high"] else "NO"
        band = f"[{scale * ours['low']:.3f}, {scale * ours['high']:.3f}]"
        other = "-" if theirs is None else f"{scale * theirs['value']:.3f}"
        print(f"  {name:<24}{scale * true:9.3f}{scale * ours['value']:9.3f} "
              f"{band:<18}{inside:<7}{other:>9} {unit}")

    print(f"\nagainst the truth:{'true':>15}{'ours':>9} {'90 % interval':<18}"
          f"{'inside':<7}{'rule':>9}")
    rule_anomalies = rule.get("anomalies", [])

    def nearest(anomalies, true):
        """The reported anomaly whose top is nearest the true one's, or None."""
        return min(anomalies, default=None,
                   key=lambda a: abs(a["top"]["value"] - true["top"]))

    for j, true in enumerate(truth["anomalies"]):
        ours, theirs = nearest(report.anomalies, true), nearest(rule_anomalies, true)
        if ours is None:
            print(f"  anomaly {j + 1} at {true['top']:.2f} m: not found")
            continue
        for name in ("top", "thickness", "area_change"):
            row(f"anomaly {j + 1} {name}", true[name], ours[name],
                None if theirs is None else theirs[name],
                "" if name == "area_change" else "m")
    print(f"  anomalies: {len(truth['anomalies'])} true, {len(report.anomalies)} "
          f"ours, {len(rule_anomalies)} the rule's")
    theirs = {c["wire"]: c for c in rule.get("cover", [])}
    for true, ours in zip(truth["cover"], report.cover):
        row(f"cover {ours['wire']}", true, ours, theirs.get(ours["wire"]), "mm", 1e3)
    for k, name in enumerate(("x", "y")):
        row(f"cage offset {name}", truth["cage_offset"][k], report.cage_offset[name],
            rule.get("cage_offset", {}).get(name), "mm", 1e3)
    radius = np.interp(report.radius_profile["depth"], truth["depth"],
                       truth["effective_radius"])
    for who, profile in (("ours", report.radius_profile),
                         ("rule", rule.get("radius_profile"))):
        if profile:
            error = 1e3 * np.sqrt(np.mean((np.asarray(profile["radius"]) - radius)**2))
            print(f"  rms radius error, {who}: {error:.1f} mm")


def main(out: Path, fast: bool) -> None:
    # The inversion works in float64 (``dshaft`` on the command line turns it on).
    jax.config.update("jax_enable_x64", True)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The record: depth against temperature per wire at each time read.
    record, shaft, spacing, iterations = the_record(fast)
    times = "no times" if record.times is None else ", ".join(
        f"{t / 3600:.1f}" for t in record.times) + " h"
    print(f"{record.source}: {len(record.wires)} wires x {record.depth.size} depths, "
          f"{times}, noise {record.noise:.3f} C")

    # 2. What the engineer knows: the design, the cage, the truck tickets' volume,
    #    the temperatures to a degree. The mix's heat, tau and beta, the placement
    #    and soil temperatures and the soil's conductivity are fitted about these.
    known = synthetic.prior_for(shaft)
    prior = ShaftPrior(**known["shaft"])

    # 3. Invert: radius per wire sector and depth (edge-preserving prior),
    #    the cage offset and the mix, by Levenberg-Marquardt on the model's exact
    #    Jacobian; intervals from Laplace's approximation.
    def progress(iteration, total, objective):
        print(f"  iteration {iteration}/{total}: objective {float(objective):.5g}")

    report = invert(record, shaft=prior, mix=known["mix"], soil=known["soil"],
                    site=known["site"], cage=Cage(**known["cage"]),
                    pour_volume=known["pour_volume"],
                    time_h=None if record.times is not None else known["time_h"],
                    spacing=spacing, iterations=iterations, progress=progress)
    print(report)

    # 4. Against the truth the record was made from.
    compare(report, shaft)

    # 5. The figures and the report (TipReport.load reads it back).
    for path in plot_tip_report(report, out, diameter=shaft.diameter,
                                cage_diameter=shaft.cage_diameter):
        print(f"wrote {path}")
    print(f"wrote {report.save(out / 'report.h5')}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="out/invert_tip",
                        help="folder for the figures and the report")
    parser.add_argument("--fast", action="store_true",
                        help="a short coarse record and inversion (a quick look)")
    args = parser.parse_args()
    main(Path(args.output), args.fast)
