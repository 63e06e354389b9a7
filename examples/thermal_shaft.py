"""Seven days of curing of a 1.2 m x 10 m drilled shaft, with TIP-like probes.

    python examples/thermal_shaft.py [spacing_m] [out.h5]

Prints the summary (peak temperature, centre-to-surface difference, the 70 C / 20 C
flags) and writes the probes to HDF5 (fields documented in dshaft/io.py).
"""

import sys

import dshaft


def main(spacing: float = 0.1, output: str = "thermal_shaft.h5") -> None:
    scene = dshaft.scenes.drilled_shaft(
        length=10.0, diameter=1.2, spacing=spacing,
        mix=dshaft.thermal.Mix(binder=400.0, w_cm=0.42),
        soil=dshaft.thermal.Soil(conductivity=1.5, heat_capacity=2.0e6,
                                 temperature=20.0, extent=2.0, depth_below_toe=2.0),
        air_temperature=dshaft.thermal.daily_cycle(25.0, 6.0, days=7),
        h_conv=10.0, placement_temperature=25.0)
    probes = dshaft.thermal.cage_probes(scene, cables=4, cover=0.075, every=0.3)
    result = dshaft.run(scene, duration=7 * 86400.0, probes=probes,
                        sample_every=900.0, output=output, progress=True)
    for key, value in result.summary.items():
        print(f"{key:24s} {value}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 0.1,
         sys.argv[2] if len(sys.argv) > 2 else "thermal_shaft.h5")
