"""Regenerate the example site's records (``examples/site/records``).

Sonic echo: four blows on each shaft from ``dshaft.scenes.pile_1d`` on 2 cm
segments (``inverse.synthetic.blows``: 2 % noise, half of it coloured, +-5 %
blow-to-blow amplitude) at 50 kHz; the inversions model the shaft on their own,
coarser grid. TIP: one run of ``inverse.tip_synthetic.record``, the full-3-D
``drilled_shaft`` at spacing 0.065 m with 24 radius sectors, read every 0.3 m on
four wires 24 h after the pour, 0.1 C of noise (an inversion runs 0.1 m, quarter
sectors). Each truth goes to ``<name>.truth.json`` beside its record, never into
the record.

- ``A1``: 8 m x 0.6 m, intact, on soil;
- ``A2``: the same with a neck of area ratio 0.65, 0.6 m thick at 3 m;
- ``B1``: 10 m x 0.75 m, a bulge of area ratio 1.3, 0.8 m thick at 6 m;
- ``B2``: 5 m x 0.9 m, thermal wires only, a 12 % neck 0.8 m thick from 2 m.

Run: ``python examples/site/make_records.py [OUTPUT_DIR]`` (about a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import dshaft
from dshaft.thermal import Mix, Soil
from inverse import synthetic, tip_synthetic
from inverse.tip_records import write_tip_csv

SOIL_A = (dshaft.SoilLayer(0.0, 3.5, 170.0, 1800.0, 0.35),
          dshaft.SoilLayer(3.5, 12.0, 250.0, 1900.0, 0.3))
SOIL_B = (dshaft.SoilLayer(0.0, 4.0, 160.0, 1800.0, 0.35),
          dshaft.SoilLayer(4.0, 14.0, 280.0, 1950.0, 0.3))
SONIC = (
    synthetic.Shaft("A1", 8.0, 0.6, 3950.0, soil=SOIL_A, pulse_width=0.6e-3),
    synthetic.Shaft("A2", 8.0, 0.6, 3950.0, soil=SOIL_A, pulse_width=0.6e-3,
                    defects=(dshaft.Defect("neck", 3.0, 0.6, 0.65),)),
    synthetic.Shaft("B1", 10.0, 0.75, 4050.0, soil=SOIL_B, pulse_width=0.7e-3,
                    defects=(dshaft.Defect("bulge", 6.0, 0.8, 1.3),)),
)
BLOWS = {"n_blows": 4, "noise": 0.02, "colour": 0.5, "resolution": 0.02,
         "sampling_rate": 50e3}
TIP = tip_synthetic.TipShaft(
    "B2", length=5.0, diameter=0.9, cage_diameter=0.75, wires=4,
    anomalies=(tip_synthetic.Anomaly(2.0, 0.8, -0.12),),
    mix=Mix(binder=400.0, w_cm=0.42),
    soil=Soil(conductivity=1.6, heat_capacity=2.1e6, temperature=18.0),
    placement_temperature=24.0, air_temperature=20.0, h_conv=10.0, time_h=24.0)
TIP_NOISE = 0.1  # C


def write_sonic(shaft: synthetic.Shaft, seed: int, out: Path) -> Path:
    times, v, force = synthetic.blows(shaft, seed=seed, **BLOWS)
    path = synthetic.write_csv(
        out / f"{shaft.name}.csv", times, v, force,
        comment=f"made by dshaft pile_1d at dz={BLOWS['resolution']} m, 4 blows, "
                f"2% noise, 50 kHz (inverse.synthetic, seed {seed})")
    synthetic.write_truth(path, shaft, model="1d", seed=seed, **BLOWS)
    return path


def write_tip(out: Path, seed: int) -> Path:
    record = tip_synthetic.record(TIP, noise=TIP_NOISE, seed=seed)
    path = write_tip_csv(
        record, out / f"{TIP.name}_tip.csv",
        comment=f"made by dshaft drilled_shaft (full 3-D, spacing "
                f"{tip_synthetic.SPACING} m), {TIP_NOISE} C noise (seed {seed})")
    tip_synthetic.write_truth(path, TIP, noise=TIP_NOISE, seed=seed)
    return path


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_sonic(s, seed, out) for seed, s in enumerate(SONIC, 1)]
    paths.append(write_tip(out, seed=len(SONIC) + 1))
    for path in paths:
        print(f"{path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "records")
