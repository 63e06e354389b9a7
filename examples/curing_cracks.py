"""Curing cracks in a drilled shaft: does the 20 C rule tell the truth?

A 1.2 m shaft, 6 m long, placed at 30 C in cold weather (8 C air, 15 C ground),
cured for 5 days on one lattice: the heat network's temperatures and degree of
hydration drive the bonded lattice's thermal strain, stiffness and strength
(``dshaft.scenes.curing_shaft``). It prints the cracking verdict beside the 20 C
rule's, how much early-age creep matters (the same run elastic), and writes the
three figures: the cracking index against time at the centre, the cage and the
surface; the section of the index at its peak; the crack map.

    python examples/curing_cracks.py [OUT_DIR]      (about 2-4 minutes on 2 cores)
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax

import dshaft
from dshaft.coupling import plots
from dshaft.thermal import Mix, Soil

jax.config.update("jax_enable_x64", True)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    scene = dshaft.scenes.curing_shaft(
        length=6.0, diameter=1.2, spacing=0.15, mix=Mix(binder=420.0, w_cm=0.40),
        soil=Soil(extent=1.5, depth_below_toe=1.5, temperature=15.0),
        air_temperature=8.0, placement_temperature=30.0)
    print(f"{scene.config.n_particles} particles, {scene.config.n_bonds} bonds")
    runs = {}
    for label, creep in (("creep (phi = 0.5)", 0.5), ("elastic (phi = 0)", 0.0)):
        result = dshaft.run(scene.with_params(creep_coefficient=creep),
                            duration=5 * 86400.0, sample_every=7200.0,
                            output=out / f"curing_phi{creep:g}.h5")
        runs[label] = result
        s = result.summary
        peak = s["peak_cracking_index"]
        crack = (f"cracks first at {s['first_crack_time_h']:.1f} h, "
                 f"{s['broken_bonds']} bonds" if s["cracked"] else "does not crack")
        print(f"{label}: peak index {peak['value']:.2f} at {peak['time_h']:.1f} h "
              f"(z = {peak['position'][2]:.2f} m); {crack}; "
              f"{s['interface_debonded_bonds']} shaft-soil bonds debonded")
    s = runs["creep (phi = 0.5)"].summary
    verdict = "passes" if s["rule_20C_passed"] else "fails"
    print(f"20 C rule: max centre-to-surface difference "
          f"{s['max_temperature_difference_C']:.1f} C, the rule {verdict}; "
          f"the mechanics {'cracks' if s['cracked'] else 'does not crack'}"
          f"{'' if s['rule_and_mechanics_agree'] else ': they disagree'}")
    for path in plots.save_all(runs["creep (phi = 0.5)"], out / "curing"):
        print(f"figure: {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/curing"))
