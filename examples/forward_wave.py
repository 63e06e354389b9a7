"""A forward wave simulation: a half-sine force pulse on one face of an FCC block.

Receivers sit on the block's axis every layer; the script writes the receiver
records to HDF5 and draws a waterfall plot (vertical velocity against time, one
trace per receiver, offset by its distance from the loaded face).

    python examples/forward_wave.py [--out wave.h5] [--plot wave.png]
"""

import argparse

import jax
import matplotlib
import numpy as np

import dshaft

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="wave.h5")
    parser.add_argument("--plot", default="wave.png")
    parser.add_argument("--cells", type=int, nargs=3, default=(4, 4, 30))
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)

    spacing, kn = 0.05, 1e7
    scene = dshaft.scenes.fcc_block(cells=tuple(args.cells), spacing=spacing, density=2400.0,
                                    kn=kn, ks=0.0, restitution=1.0, fixed="none",
                                    periodic=(True, True, False))
    mass = float(scene.params["mass"])
    c_p = spacing * np.sqrt(kn / mass)  # PHYSICS.md: [100] with ks = 0
    # The pulse lasts ten one-bond transit times d / c_p, so the lattice carries it
    # without much dispersion.
    pulse = 10 * spacing / c_p
    scene = dshaft.scenes.with_load(scene, "half_sine", "top", direction=(0, 0, -1),
                                    amplitude=10.0, duration=pulse)
    ref = scene.config.reference
    # One receiver per layer: the node of each layer closest to the block's axis.
    centre = ref[:, :2].mean(0)
    layers = np.unique(np.round(ref[:, 2], 9))[::-1]
    nodes = [int(np.argmin(np.where(np.isclose(ref[:, 2], z), np.linalg.norm(
        ref[:, :2] - centre, axis=1), np.inf))) for z in layers]
    height = layers[0] - layers[-1]
    result = dshaft.run(scene, duration=1.5 * height / c_p + pulse,
                        receivers={"velocity": nodes}, sample_every=4, dtype="float64")
    result.save(args.out)
    print(f"{len(nodes)} receivers, {len(result.times)} samples, dt = {result.dt:.3g} s; "
          f"wrote {args.out}")

    v = np.asarray(result.receivers["velocity"])[:, :, 2]
    t = np.asarray(result.times) * 1e3
    depth = layers[0] - layers
    scale = 0.6 * (depth[1] - depth[0]) / max(np.abs(v).max(), 1e-30)
    fig, ax = plt.subplots(figsize=(6, 6))
    for k in range(len(nodes)):
        ax.plot(t, depth[k] + scale * v[:, k], color="k", lw=0.6)
    ax.plot(depth / c_p * 1e3, depth, "r--", lw=0.8, label="d sqrt(k/m) (PHYSICS.md)")
    ax.invert_yaxis()
    ax.set(xlabel="time (ms)", ylabel="distance from the loaded face (m)",
           title="Half-sine pulse through an FCC block")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
