"""``dshaft invert sonic-echo RECORD [RECORD ...] --length L --diameter D ...``.

Registered with the core through the ``dshaft.commands`` entry point as ``COMMAND``;
``dshaft.cli`` calls ``COMMAND.main(argv) -> int`` with x64 on. Several records
are inverted jointly (one shaft). Without ``--json`` the report is printed as
text (``str(Report)``); with it, stdout holds exactly one JSON object,
``Report.to_json()`` (``verdict``, ``summary``, ``length``, ``wave_speed``,
``defects``, ``evidence``, ``misfit``, ``seconds``, ...; a non-finite number is
``null``). ``-o`` saves the report (.json, .h5 or .hdf5), ``--plots DIR`` draws
``inverse.plots.plot_report``'s figures. A progress bar (tqdm, stderr) counts the
model orders unless ``--no-progress``.

Exit status 0 whatever the verdict. Bad input (a missing or unreadable record, a
malformed range, a non-positive size, an unknown option, a record too short for
the shaft's toe echo) raises ``InputError``: dshaft prints one line and exits 2.
Everything that can be checked before the inversion starts is checked first.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

from dshaft.errors import InputError
from dshaft.plugins import Command
from dshaft.scenes.piles import TOES, SoilLayer
from inverse.prior import ShaftPrior
from inverse.profile import REGULARISERS
from inverse.records import load_record
from inverse.sonic_echo import MODELS, invert

REPORT_SUFFIXES = (".json", ".h5", ".hdf5")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise InputError(f"invert: {message}")


def _positive(unit: str):
    """An argparse type: a finite number > 0, in ``unit``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (np.isfinite(value) and value > 0.0):
            raise argparse.ArgumentTypeError(f"{text} must be a finite number > 0 "
                                             f"({unit})")
        return value

    return parse


def _range(unit: str):
    """An argparse type: ``LOW:HIGH`` with 0 < LOW < HIGH, in ``unit``."""

    def parse(text: str) -> tuple[float, float]:
        low, colon, high = text.partition(":")
        try:
            pair = (float(low), float(high)) if colon else None
        except ValueError:
            pair = None
        if pair is None or not (np.all(np.isfinite(pair)) and 0.0 < pair[0] < pair[1]):
            raise argparse.ArgumentTypeError(f"{text!r} must be LOW:HIGH with "
                                             f"0 < LOW < HIGH ({unit}), e.g. 3500:4500")
        return pair

    return parse


def _radii(text: str) -> list[float]:
    """An argparse type: one or more sensor radii ``R[,R...]`` (m), each >= 0."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(np.isfinite(v) and v >= 0.0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} must be one radius or a comma "
                                         "separated list, each >= 0 (m)")
    return values


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dshaft invert", description="invert wave records for defects")
    sub = p.add_subparsers(dest="method", parser_class=_Parser)
    s = sub.add_parser("sonic-echo", help="sonic-echo (pulse-echo) head records")
    s.add_argument("records", nargs="+", metavar="RECORD",
                   help="CSV or dshaft result file; several are inverted jointly")
    s.add_argument("--length", type=_positive("m"), required=True,
                   help="as-built length, m (head to toe)")
    s.add_argument("--diameter", type=_positive("m"), required=True,
                   help="nominal diameter, m")
    s.add_argument("--wave-speed", type=_positive("m/s"), default=4000.0,
                   help="nominal bar speed of the concrete, m/s (default 4000)")
    s.add_argument("--wave-speed-range", type=_range("m/s"), metavar="LOW:HIGH",
                   help="range the bar speed is known within (default +-12.5 %%)")
    s.add_argument("--length-range", type=_range("m"), metavar="LOW:HIGH",
                   help="range the length is sought in (default +-10 %%)")
    s.add_argument("--toe", choices=TOES, default="soil", help="expected support")
    s.add_argument("--soil", type=_soil, metavar="TOP:BOTTOM:VS[,...]",
                   help="soil layers from a log: depths (m below the head) and "
                        "shear-wave speed (m/s), e.g. 0:6.5:180,6.5:25:260")
    s.add_argument("--profile", choices=REGULARISERS, default=None,
                   help="also fit an impedance profile on a grid of cells (total "
                        "variation or smoothness regularised) for profile.png")
    s.add_argument("--profile-weight", type=_positive(""), default=2.0,
                   help="the profile's regularisation weight (default 2)")
    s.add_argument("--density", type=_positive("kg/m^3"), default=2400.0,
                   help="concrete density, kg/m^3")
    s.add_argument("--model", choices=MODELS, default="1d",
                   help="1d rod (impedance only) or 3d")
    s.add_argument("--max-defects", type=int, default=3,
                   help="largest number of defects tried (0..5, default 3)")
    s.add_argument("--sensor-radius", type=_radii, metavar="R[,R...]",
                   help="sensor distance(s) from the hammer, m (overrides the file)")
    s.add_argument("--columns", choices=("blows", "sensors"), default="blows",
                   help="numbered velocity columns are blows (averaged) or sensors")
    for quantity, units in (("time", "s, ms, us"), ("velocity", "m/s, mm/s"),
                            ("acceleration", "m/s^2, g"), ("force", "N, kN")):
        s.add_argument(f"--{quantity}-unit", metavar="UNIT",
                       help=f"unit of a bare '{quantity}' column ({units})")
    s.add_argument("--json", action="store_true", help="print the report as JSON")
    s.add_argument("--plots", metavar="DIR", help="write the report's figures to DIR")
    s.add_argument("-o", "--output", metavar="REPORT",
                   help="save the report (.json, .h5 or .hdf5)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _soil(text: str) -> list:
    """``TOP:BOTTOM:VS[,...]`` as ``dshaft.SoilLayer`` records."""
    layers = []
    for k, part in enumerate(text.split(",")):
        try:
            top, bottom, vs = (float(x) for x in part.split(":"))
        except ValueError:
            raise InputError(f"invert: --soil layer {k + 1} {part!r} must be "
                             "TOP:BOTTOM:VS (m, m, m/s)") from None
        layers.append(SoilLayer(top, bottom, vs))
    return layers


def _check_output(args) -> None:
    """Fail before the inversion on an output that could not be written after it."""
    if args.output is not None:
        path = Path(args.output)
        if path.suffix.lower() not in REPORT_SUFFIXES:
            raise InputError(f"invert: -o {args.output!r}: the suffix must be one of "
                             f"{', '.join(REPORT_SUFFIXES)}")
        if not path.parent.is_dir():
            raise InputError(f"invert: -o {args.output!r}: the directory "
                             f"{str(path.parent)!r} does not exist")
    if args.plots is not None and Path(args.plots).exists() and not Path(
            args.plots).is_dir():
        raise InputError(f"invert: --plots {args.plots!r} is a file; give a directory")
    if args.model == "3d" and importlib.util.find_spec("inverse.shaft3d") is None:
        raise InputError("invert: --model '3d' is not available in this install "
                         "(no inverse.shaft3d): use --model 1d")


def _records(args) -> list:
    """The records, each error prefixed by its path where it does not name it."""
    records = []
    for path in args.records:
        try:
            records.append(load_record(
                path, columns=args.columns, time_unit=args.time_unit,
                velocity_unit=args.velocity_unit, force_unit=args.force_unit,
                acceleration_unit=args.acceleration_unit,
                sensor_radius=args.sensor_radius))
        except InputError as exc:
            message = str(exc)
            if Path(path).name in message:
                raise
            raise InputError(f"{path}: {message}") from None
    return records


def _json_text(obj) -> str:
    """``obj`` as strict JSON: numpy scalars and arrays as numbers and lists, NaN
    and infinities as null."""

    def plain(value):
        if isinstance(value, np.ndarray | np.generic):
            return value.tolist()
        raise TypeError(f"{type(value).__name__} is not JSON serialisable")

    loose = json.dumps(obj, default=plain)
    return json.dumps(json.loads(loose, parse_constant=lambda _: None), indent=1)


def _sonic_echo(args) -> int:
    _check_output(args)
    prior = ShaftPrior(length=args.length, diameter=args.diameter,
                       wave_speed=args.wave_speed,
                       wave_speed_range=args.wave_speed_range,
                       length_range=args.length_range, toe=args.toe,
                       density=args.density, soil=args.soil)
    records = _records(args)
    report = invert(records, shaft=prior, model=args.model,
                    max_defects=args.max_defects, progress=not args.no_progress,
                    sensor_radius=args.sensor_radius, profile=args.profile,
                    profile_weight=args.profile_weight)
    # With --json, stdout is the JSON object alone; where the files went goes to
    # stderr.
    notes = sys.stderr if args.json else sys.stdout
    print(_json_text(report.to_json()) if args.json else str(report))
    if args.output is not None:
        print(f"wrote {report.save(args.output)}", file=notes)
    if args.plots is not None:
        from inverse.plots import plot_report  # matplotlib only when drawing

        paths = plot_report(report, args.plots)
        print(f"plots: {', '.join(str(p) for p in paths)}", file=notes)
    sys.stdout.flush()
    return 0


def main(argv: list[str]) -> int:
    """``dshaft invert ARGV``: the exit status (see the module docstring)."""
    args = _parser().parse_args(list(argv))
    if args.method is None:
        raise InputError("invert: choose a method: sonic-echo")
    return _sonic_echo(args)


COMMAND = Command(name="invert", help="invert wave records for defects (inverse/)",
                  main=main)
