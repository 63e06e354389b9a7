"""Regenerate the shipped synthetic sonic-echo records in this folder.

Each record is four blows on one shaft from ``dshaft.scenes.pile_1d`` on 2 cm
segments (``inverse.synthetic.blows``: 2 % noise, half of it coloured, +-5 %
blow-to-blow amplitude), sampled at 50 kHz, written as ``<name>.csv`` for
``inverse.load_record``; the shaft's truth goes to ``<name>.truth.json`` beside
it, never into the CSV.

- ``intact_15m``: 15 m x 0.9 m, intact, on soil;
- ``neck_15m``: the same shaft with a neck of area ratio 0.7, 0.5 m thick at 6 m;
- ``two_defects_18m``: 18 m x 0.75 m, a neck at 5 m and a bulge at 11 m.

Run: ``python examples/records/make_records.py [OUTPUT_DIR]`` (a few seconds).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import dshaft
from inverse import synthetic

SOIL_15 = (dshaft.SoilLayer(0.0, 6.5, 180.0, 1800.0, 0.35),
           dshaft.SoilLayer(6.5, 25.0, 260.0, 1900.0, 0.3))
SOIL_18 = (dshaft.SoilLayer(0.0, 3.0, 150.0, 1750.0, 0.35),
           dshaft.SoilLayer(3.0, 9.0, 220.0, 1850.0, 0.3),
           dshaft.SoilLayer(9.0, 28.0, 320.0, 1950.0, 0.3))
INTACT = synthetic.Shaft("intact_15m", 15.0, 0.9, 3950.0, soil=SOIL_15, toe="soil",
                         pulse_width=1.0e-3)
NECK = dataclasses.replace(INTACT, name="neck_15m",
                           defects=(dshaft.Defect("neck", 6.0, 0.5, 0.7),))
TWO = synthetic.Shaft("two_defects_18m", 18.0, 0.75, 4080.0, soil=SOIL_18, toe="soil",
                      pulse_width=0.8e-3,
                      defects=(dshaft.Defect("neck", 5.0, 0.6, 0.75),
                               dshaft.Defect("bulge", 11.0, 1.0, 1.3)))
BLOWS = {"n_blows": 4, "noise": 0.02, "colour": 0.5, "resolution": 0.02,
         "sampling_rate": 50e3}


def write(shaft: synthetic.Shaft, seed: int, out: Path) -> Path:
    times, v, force = synthetic.blows(shaft, seed=seed, **BLOWS)
    comment = (f"made by dshaft pile_1d at dz={BLOWS['resolution']} m, "
               f"{BLOWS['n_blows']} blows, {BLOWS['noise']:.0%} noise, "
               f"{BLOWS['sampling_rate'] / 1e3:g} kHz (inverse.synthetic, seed {seed})")
    path = synthetic.write_csv(out / f"{shaft.name}.csv", times, v, force,
                               comment=comment)
    synthetic.write_truth(path, shaft, model="1d", segment_m=BLOWS["resolution"],
                          n_blows=BLOWS["n_blows"], noise=BLOWS["noise"],
                          colour=BLOWS["colour"],
                          sampling_rate_hz=BLOWS["sampling_rate"], seed=seed)
    return path


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for seed, shaft in enumerate((INTACT, NECK, TWO), 1):
        path = write(shaft, seed, out)
        print(f"{path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent)
