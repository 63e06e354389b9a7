"""Regenerate the shipped synthetic TIP (thermal-wire) records in this folder.

Each is one run of ``inverse.tip_synthetic.record`` on a shaft of
``inverse.tip_synthetic.EXAMPLES``: the full-3-D ``drilled_shaft`` at spacing
0.065 m with 24 radius sectors and 1.2 m of soil round and below it (an inversion
runs 0.1 m and 0.8 m), read every 0.3 m on each wire 24 h after the pour, with
0.1 C of Gaussian noise; written as ``<name>.csv`` for ``inverse.load_tip``, the
truth in ``<name>.truth.json`` beside it, never in the CSV.

- ``tip_intact``: 1.2 m x 10 m, four wires on a centred cage (1.05 m);
- ``tip_neck``: the same with a 10 % neck 1 m thick from 4 m;
- ``tip_cage_offset``: intact, the cage 50 mm off the axis towards 30 deg;
- ``tip_inclusion``: eight wires, a one-sided soil inclusion of 8 % of the
  section, 0.8 m thick from 6 m, centred at 135 deg over +-60 deg.

Run: ``python examples/records/tip_make_records.py [OUTPUT_DIR]`` (under a
minute a record on two cores).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from inverse import tip_synthetic

NOISE = 0.1  # C


def write(name: str, seed: int, out: Path) -> Path:
    shaft = tip_synthetic.EXAMPLES[name]
    record = tip_synthetic.record(shaft, noise=NOISE, seed=seed)
    comment = (f"made by dshaft drilled_shaft (full 3-D, spacing "
               f"{tip_synthetic.SPACING} m, {tip_synthetic.SECTORS} sectors), "
               f"{NOISE} C noise (inverse.tip_synthetic, seed {seed}); wires at "
               + ", ".join(f"{a:g}" for a in shaft.wire_angles) + " deg")
    path = tip_synthetic.write_tip_csv(record, out / f"{name}.csv", comment=comment)
    tip_synthetic.write_truth(path, shaft, noise=NOISE, seed=seed)
    return path


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for seed, name in enumerate(tip_synthetic.EXAMPLES, 1):
        start = time.perf_counter()
        path = write(name, seed, out)
        print(f"{path} ({path.stat().st_size / 1e3:.0f} kB, "
              f"{time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent)
