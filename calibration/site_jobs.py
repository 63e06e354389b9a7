"""The stiffness calibration as a site-batch job (``dshaft batch``): ``calibration``.

Registered with the core through the entry-point group ``dshaft.site_jobs`` as
``KINDS``. A ``calibration`` job fits the lattice's contact stiffness to the P
and S wave speeds (``wave = "bulk"``) or the bar speed (``"bar"``) of the
concrete's ``youngs``, ``poisson`` and density (the job's, else the shaft's) at
``spacing``, as ``dshaft calibrate stiffness`` does; the result is the fit's
``to_dict()`` (less its wall time) and a ``headline``. An infeasible or
unconverged fit is a finished job: its ``feasible``, ``converged`` and
``reason`` say so.
"""

from __future__ import annotations

from pathlib import Path

from calibration.fit import check_fit_inputs, fit_wave_speeds
from calibration.targets import targets_from_material
from dshaft.site.jobs import JobKind, Option, always_3d


def _targets(shaft, options) -> dict:
    """fit_wave_speeds' target and material arguments from the job's options."""
    density = options["density"] or shaft.density
    t = targets_from_material(options["youngs"], options["poisson"], density)
    bar = options["wave"] == "bar"
    return {"target_cp": t.bar if bar else t.cp, "target_cs": None if bar else t.cs,
            "spacing": options["spacing"], "density": density,
            "orientation": options["orientation"], "kind": options["wave"],
            "tol": options["tol"]}


def _check(shaft, job) -> None:
    check_fit_inputs(**_targets(shaft, job.options))


def run_calibration(shaft, job, out_dir: Path) -> dict:
    """``calibration.fit_wave_speeds`` for the job's material and lattice."""
    options = job.options
    fit = fit_wave_speeds(**_targets(shaft, options), rotations=options["rotations"],
                          max_iterations=options["max_iterations"],
                          width=options["width"])
    out = fit.to_dict()
    del out["seconds"]
    speeds = f"cp {fit.cp:.1f} m/s (target {fit.target_cp:.1f})"
    if fit.cs is not None and fit.target_cs is not None:
        speeds += f", cs {fit.cs:.1f} m/s (target {fit.target_cs:.1f})"
    state = ("converged" if fit.converged and fit.feasible
             else f"not converged: {fit.reason or 'iteration limit'}")
    return {**out, "headline": f"kn {fit.kn:.4g} N/m, ks {fit.ks:.4g} N/m; "
                               f"{speeds}; {state}"}


KINDS = (
    JobKind("calibration", run_calibration, options=(
        Option("youngs", "float", required=True, help="Young's modulus, Pa"),
        Option("poisson", "float", required=True, help="Poisson ratio"),
        Option("spacing", "float", required=True, help="particle spacing, m"),
        Option("density", "float", None, help="kg/m^3 (default: the shaft's)"),
        Option("orientation", "str", "111", choices=("100", "110", "111"),
               help="lattice direction along z"),
        Option("wave", "str", "bulk", choices=("bulk", "bar"),
               help="bulk (P and S) or bar (the bar speed)"),
        Option("rotations", "bool", True, help="particles rotate"),
        Option("tol", "float", 1e-3, help="relative speed tolerance"),
        Option("max_iterations", "int", 30, help="fit iterations"),
        Option("width", "float", 24.0, help="pulse width / spacing")),
        three_d=always_3d, check=_check,
        help="contact stiffness fitted to the concrete's wave speeds"),
)
