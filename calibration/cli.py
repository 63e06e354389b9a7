"""``dshaft calibrate stiffness | restitution | list``.

Registered with the core through the ``dshaft.commands`` entry point as ``COMMAND``;
``dshaft.cli`` calls ``COMMAND.main(argv) -> int``. Bad input raises ``InputError``
(dshaft prints one line and exits with status 2). ``--json`` prints the fit's fields
(``kn, ks, cp, cs, iterations, simulations, history, feasible, target_cp, target_cs,
rel_error_cp, rel_error_cs`` or ``damping, restitution, iterations, contact_time,
target, rel_error``) plus ``seconds``. A progress bar (tqdm, on stderr) shows the
iterations of a fit unless ``--no-progress``. Exit status 0 for a converged fit,
1 for one that is infeasible (``feasible`` false, with ``reason``) or did not
converge; the result is printed either way.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from calibration.db import CalibrationDB
from calibration.fit import WaveSpeedFit, fit_wave_speeds
from calibration.restitution import RestitutionFit, fit_restitution
from calibration.targets import targets_from_material
from dshaft.errors import InputError
from dshaft.plugins import Command


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise InputError(f"calibrate: {message}")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dshaft calibrate", description="calibrate micro-parameters")
    sub = p.add_subparsers(dest="what", parser_class=_Parser)
    s = sub.add_parser("stiffness", help="fit kn, ks to the P and S wave speeds")
    s.add_argument("--youngs", type=float, required=True, help="Young's modulus, Pa")
    s.add_argument("--poisson", type=float, required=True, help="Poisson ratio")
    s.add_argument("--density", type=float, required=True, help="kg/m^3")
    s.add_argument("--spacing", type=float, required=True, help="particle spacing, m")
    s.add_argument("--orientation", default="111", help="100, 110 or 111")
    s.add_argument("--kind", default="bulk", help="bulk (P and S) or bar (bar speed)")
    s.add_argument("--no-rotations", action="store_true",
                   help="particles do not rotate")
    s.add_argument("--tol", type=float, default=1e-3, help="relative speed tolerance")
    s.add_argument("--max-iterations", type=int, default=30)
    s.add_argument("--width", type=float, default=24.0, help="pulse width / spacing")
    _common(s)
    r = sub.add_parser("restitution", help="fit the damping ratio to a restitution")
    r.add_argument("--e", type=float, required=True, help="target restitution (0, 1]")
    r.add_argument("--contact", default="hertz", help="hertz or linear")
    r.add_argument("--radius", type=float, default=0.01, help="m")
    r.add_argument("--density", type=float, default=2500.0, help="kg/m^3")
    r.add_argument("--youngs", type=float, default=7e10, help="Pa (hertz)")
    r.add_argument("--poisson", type=float, default=0.22, help="(hertz)")
    r.add_argument("--kn", type=float, default=None, help="N/m (linear)")
    r.add_argument("--velocity", type=float, default=1.0, help="impact speed, m/s")
    r.add_argument("--tol", type=float, default=1e-4)
    _common(r)
    lst = sub.add_parser("list", help="list the stored calibrations")
    lst.add_argument("--db", metavar="PATH", help="database file (default: user data dir)")
    lst.add_argument("--json", action="store_true")
    return p


def _common(p):
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--save", metavar="MATERIAL", help="store the result under MATERIAL")
    p.add_argument("--notes", default="", help="notes stored with --save")
    p.add_argument("--db", metavar="PATH", help="database file (default: user data dir)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def _stiffness(args) -> tuple[WaveSpeedFit, dict]:
    t = targets_from_material(args.youngs, args.poisson, args.density)
    bar = args.kind == "bar"
    fit = fit_wave_speeds(
        target_cp=t.bar if bar else t.cp, target_cs=None if bar else t.cs,
        spacing=args.spacing, density=args.density, orientation=args.orientation,
        kind=args.kind, rotations=not args.no_rotations, tol=args.tol,
        max_iterations=args.max_iterations, width=args.width,
        progress=not args.no_progress)
    return fit, fit.to_dict()


def _restitution(args) -> tuple[RestitutionFit, dict]:
    fit = fit_restitution(target=args.e, contact=args.contact, radius=args.radius,
                          density=args.density, youngs=args.youngs,
                          poisson=args.poisson, velocity=args.velocity, kn=args.kn,
                          tol=args.tol, progress=not args.no_progress)
    return fit, fit.to_dict()


def _print_fit(out: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(_clean(out), indent=1))
        return
    skip = {"history", "velocity_sweep"}
    for key, value in out.items():
        if key not in skip:
            print(f"{key:24s} {value}")
    if "velocity_sweep" in out:
        for row in out["velocity_sweep"]:
            print(f"  e({row['velocity']:.4g} m/s) = {row['restitution']:.6f}")


def _list(args) -> int:
    db = CalibrationDB(args.db)
    rows = db.list()
    if args.json:
        print(json.dumps(_clean(rows), indent=1))
        return 0
    print(f"{len(rows)} calibrations in {db.path}")
    for r in rows:
        d = r["data"]
        vals = (f"kn={d['kn']:.4g} ks={d['ks']:.4g}" if "kn" in d and d.get("kind") !=
                "collision" else f"damping={d.get('damping', float('nan')):.5g}")
        print(f"{r['material']:16s} {r['kind']:9s} {r['packing']:4s} "
              f"[{r['orientation'] or '-'}] d={r['spacing']:.4g} m {r['contact']:13s} "
              f"rot={int(r['rotations'])} v{r['version']}  {vals}")
    return 0


def main(argv: list[str]) -> int:
    """``dshaft calibrate ARGV``: the exit status (see the module docstring)."""
    args = _parser().parse_args(list(argv))
    if args.what is None:
        raise InputError("calibrate: choose stiffness, restitution or list")
    if args.what == "list":
        return _list(args)
    start = time.perf_counter()
    fit, out = _stiffness(args) if args.what == "stiffness" else _restitution(args)
    out["seconds"] = time.perf_counter() - start
    if args.save:
        key = CalibrationDB(args.db).put(fit, material=args.save, notes=args.notes)
        out["saved"] = key
    _print_fit(out, args.json)
    sys.stdout.flush()
    ok = out.get("converged", True) and out.get("feasible", True)
    return 0 if ok else 1


COMMAND = Command(name="calibrate", help="calibrate micro-parameters (calibration/)",
                  main=main)
