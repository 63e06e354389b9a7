"""Calibrate a C30/37 concrete and a dense sand at two lattice spacings.

Fits kn and ks of an FCC lattice ([111] along z, rotating particles) to the P- and
S-wave speeds of each material by gradients through the simulation, stores every
fit in a calibration database and plots the loss history and the speeds against
iteration.

    python examples/calibrate_concrete.py [--db cal.sqlite] [--out calibration.png]
        [--width 24] [--float32]

Without ``--db`` the fits go to the default database in the user's data directory.
The fits run in float64 (``--float32``: in float32).
"""

from __future__ import annotations

import argparse

import jax

from calibration import CalibrationDB, fit_wave_speeds, targets_from_material

MATERIALS = {
    # name: (Young's modulus Pa, Poisson ratio, density kg/m^3)
    "C30/37": (33e9, 0.2, 2400.0),  # EN 1992-1-1 table 3.1: E_cm = 33 GPa
    "dense sand": (80e6, 0.3, 2000.0),
}
SPACINGS = (0.05, 0.025)  # m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--db", help="calibration database (default: user data dir)")
    parser.add_argument("--out", default="calibration.png", help="figure path")
    parser.add_argument("--width", type=float, default=24.0, help="pulse width / d")
    parser.add_argument("--float32", action="store_true", help="fit in float32")
    args = parser.parse_args()
    dtype = "float32" if args.float32 else "float64"
    if dtype == "float64":  # the process's switch, set once by the script's entry
        jax.config.update("jax_enable_x64", True)
    db = CalibrationDB(args.db)
    fits = {}
    for name, (youngs, poisson, density) in MATERIALS.items():
        t = targets_from_material(youngs, poisson, density)
        for spacing in SPACINGS:
            fit = fit_wave_speeds(target_cp=t.cp, target_cs=t.cs, spacing=spacing,
                                  density=density, orientation="111", kind="bulk",
                                  rotations=True, tol=1e-3, width=args.width,
                                  progress=True, dtype=dtype)
            db.put(fit, material=name, notes="examples/calibrate_concrete.py")
            fits[(name, spacing)] = fit
            print(f"{name:11s} d = {spacing:.3f} m: kn = {fit.kn:.4g} N/m, "
                  f"ks = {fit.ks:.4g} N/m, c_p = {fit.cp:.1f} m/s "
                  f"({fit.rel_error_cp:.1e}), c_s = {fit.cs:.1f} m/s "
                  f"({fit.rel_error_cs:.1e}), {fit.iterations} iterations, "
                  f"{fit.simulations} simulations, {fit.seconds:.0f} s")
    print(f"stored in {db.path}")
    plot(fits, args.out)
    print(f"wrote {args.out}")


def plot(fits, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_loss, ax_speed) = plt.subplots(1, 2, figsize=(10, 4))
    for (name, spacing), fit in fits.items():
        it = [h["iteration"] for h in fit.history]
        label = f"{name}, d = {spacing} m"
        ax_loss.semilogy(it, [max(h["loss"], 1e-16) for h in fit.history], "o-",
                         label=label)
        (line,) = ax_speed.plot(it, [h["cp"] / fit.target_cp for h in fit.history],
                                "o-", label=f"{label}: c_p")
        ax_speed.plot(it, [h["cs"] / fit.target_cs for h in fit.history], "s--",
                      color=line.get_color(), label=f"{label}: c_s")
    ax_loss.set_xlabel("iteration")
    ax_loss.set_ylabel("loss 1/2 |log(c / c_target)|^2")
    ax_speed.set_xlabel("iteration")
    ax_speed.set_ylabel("speed / target")
    ax_speed.axhline(1.0, color="k", lw=0.5)
    ax_speed.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
