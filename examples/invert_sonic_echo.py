"""Sonic echo, inverse: find the neck in a 15 m, 0.9 m shaft from its head record.

``examples/records/neck_15m.csv`` is a synthetic pulse-echo record (four blows at
50 kHz, 2 % noise) of a 15 m shaft with a 0.5 m neck at 6 m (area ratio 0.7);
its ``.truth.json`` holds the shaft it was made from. The inversion is told only
what a site engineer knows: the as-built length and diameter and a nominal wave
speed. It reports the verdict, the length, the wave speed and each defect, every
number with its 90 % credible interval, then compares them with the truth.

Writes, into OUTPUT_DIR (default ``sonic_echo_plots/``): ``records.png``,
``profile.png``, ``posterior.png`` (``inverse.plots``) and ``report.json``.

Run: ``python examples/invert_sonic_echo.py [OUTPUT_DIR]`` (about a minute on two
cores, most of it compiling). The same from the shell:
``dshaft invert sonic-echo examples/records/neck_15m.csv --length 15 --diameter 0.9
--soil 0:6.5:200,6.5:25:240 --plots OUTPUT_DIR -o OUTPUT_DIR/report.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax

from dshaft import SoilLayer
from inverse import load_record
from inverse.plots import plot_report
from inverse.prior import ShaftPrior
from inverse.sonic_echo import invert
from inverse.synthetic import read_truth

RECORD = Path(__file__).resolve().parent / "records" / "neck_15m.csv"


def compare(report, truth) -> None:
    """Print each true number beside the inverted one and whether its interval
    holds it."""

    def row(name, true, q, unit):
        inside = "yes" if q["low"] <= true <= q["high"] else "NO"
        band = f"[{q['low']:.2f}, {q['high']:.2f}] {unit}"
        print(f"  {name:<22} {true:8.2f} {q['value']:8.2f}  {band:<22} {inside}")

    print(f"\nagainst the truth:{'true':>14} {'found':>8}  {'90 % interval':<22} "
          "inside")
    row("length", truth.length, report.length, "m")
    row("wave speed", truth.wave_speed, report.wave_speed, "m/s")
    for j, (true, found) in enumerate(zip(truth.defects, report.defects)):
        for name in ("top", "thickness", "area_ratio"):
            row(f"defect {j + 1} {name}", getattr(true, name), found[name],
                "" if name == "area_ratio" else "m")
    if len(truth.defects) != len(report.defects):
        print(f"  {len(truth.defects)} true defect(s), {len(report.defects)} "
              "reported")


def main(out: Path) -> None:
    # The inversion works in float64 (``dshaft`` on the command line turns it on).
    jax.config.update("jax_enable_x64", True)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The record: the CSV's numbered velocity columns are blows of one sensor,
    #    averaged into one column; the noise comes from their spread. The sign is
    #    set so the first arrival is positive (down, as PIT plots it).
    record = load_record(RECORD, columns="blows")
    print(f"{record.source}: {record.times.size} samples at "
          f"{record.sampling_rate / 1e3:.0f} kHz, {record.blows} blows, noise "
          f"{record.noise[0]:.2e} m/s")

    # 2. What is known of the shaft as built. Without ranges the wave speed is
    #    sought within +-12.5 % of the nominal and the length within +-10 %. The
    #    soil log's layers (their speeds some 10 % off the truth's) let the fit
    #    tell a change of soil from a change of section.
    soil = [SoilLayer(0.0, 6.5, 200.0), SoilLayer(6.5, 25.0, 240.0)]
    prior = ShaftPrior(length=15.0, diameter=0.9, wave_speed=4000.0, toe="soil",
                       soil=soil)

    # 3. Invert: the intact model first, then one defect more at a time up to
    #    max_defects; the model order with the highest evidence is reported.
    #    The verdict is "defect" only when the evidence favours the defects
    #    strongly (log Bayes factor over the intact model above 3); a weaker case
    #    is "inconclusive", with the best-fitting defects still listed. The 1-D rod sees only impedance:
    #    a neck, an inclusion and a void of the same section are one reflector,
    #    reported as a "neck".
    report = invert(record, shaft=prior, model="1d", max_defects=3, progress=True)
    print(report)

    # 4. Against the truth the record was made from.
    truth, _ = read_truth(RECORD)
    compare(report, truth)

    # 5. The figures and the report (report.save(".h5") also keeps the records,
    #    the profile and the posterior draws).
    for path in plot_report(report, out):
        print(f"wrote {path}")
    print(f"wrote {report.save(out / 'report.json')}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("sonic_echo_plots"))
