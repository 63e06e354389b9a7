"""``dshaft invert sonic-echo RECORD [RECORD ...] --length L --diameter D ...`` and
``dshaft invert tip WIRES [WIRES ...] --length L --diameter D --cage-diameter C ...``.

Registered with the core through the ``dshaft.commands`` entry point as ``COMMAND``;
``dshaft.cli`` calls ``COMMAND.main(argv) -> int`` with x64 on. Several records
are inverted jointly (one shaft). Without ``--json`` the report is printed as
text (``str(report)``); with it, stdout holds exactly one JSON object, the
report's ``to_json()`` (a non-finite number is ``null``). ``-o`` saves the report
(.json, .h5 or .hdf5), ``--plots DIR`` draws its figures. A progress bar (tqdm,
stderr) runs unless ``--no-progress``.

sonic-echo: ``inverse.sonic_echo.invert``; the JSON is ``Report.to_json()``
(``verdict``, ``summary``, ``length``, ``wave_speed``, ``defects``, ``evidence``,
``misfit``, ``seconds``, ...), the figures ``inverse.plots.plot_report``'s.

tip (thermal integrity profiling, ASTM D7949): ``inverse.tip.invert`` of
thermal-wire records (``inverse.tip_records.load_tip``: CSV or dshaft HDF5) with
``--wire-angles`` (degrees, one per wire, in the record's order), the cage's
diameter, an optional ``--pour-volume`` and a ``--mix`` TOML file of as-designed
``[mix]``, ``[soil]`` and ``[site]`` tables (``read_mix_file``); the JSON is
``TipReport.to_json()`` (``verdict``, ``anomalies``, ``radius_profile``,
``cover``, ``cage_offset``, ``linear_rule``, ``seconds``, ...), the figures
``inverse.tip_plots.plot_tip_report``'s.

Exit status 0 whatever the verdict. Bad input (a missing or unreadable record, a
malformed range, a non-positive size, an unknown option, a record too short for
the shaft's toe echo; for tip an unknown ``--mix`` table or key, a number of
``--wire-angles`` other than the record's wires, a cage no smaller than the shaft,
a reading below the toe) raises ``InputError``: dshaft prints one line and exits 2.
Everything that can be checked before the inversion starts is checked first.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

from dshaft import checks, thermal
from dshaft.errors import InputError
from dshaft.plugins import Command
from dshaft.scenes.piles import TOES, SoilLayer
from dshaft.thermal.air import air_series
from inverse.prior import ShaftPrior
from inverse.profile import REGULARISERS
from inverse.records import load_record
from inverse.sonic_echo import MODELS, invert

REPORT_SUFFIXES = (".json", ".h5", ".hdf5")
MIX_TABLES = ("mix", "soil", "site")
SITE_KEYS = ("placement_temperature", "air_temperature", "h_conv")
# The thermal model wants a few lattice spacings across the shaft to see its
# section at all (the inversion's default 0.1 m gives 12 across a 1.2 m shaft).
MIN_NODES_PER_DIAMETER = 4.0
# A poured volume outside this range of the nominal pi D^2 L / 4 is a wrong unit
# (litres, cubic yards) rather than an over-break: the rule scaled to it would put
# every radius off by more than 40 %.
POUR_RANGE = (0.5, 2.0)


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
    p = _Parser(prog="dshaft invert",
                description="invert sonic-echo or thermal-wire records for defects")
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
    _tip_parser(sub)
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


def _records(args) -> list:
    """The sonic-echo records (``_load_each``)."""
    return _load_each(args.records, lambda path: load_record(
        path, columns=args.columns, time_unit=args.time_unit,
        velocity_unit=args.velocity_unit, force_unit=args.force_unit,
        acceleration_unit=args.acceleration_unit, sensor_radius=args.sensor_radius))


def _load_each(paths, load) -> list:
    """``load(path)`` of each path, each error prefixed by its path where it does
    not name it."""
    records = []
    for path in paths:
        try:
            records.append(load(path))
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
    if args.model == "3d" and importlib.util.find_spec("inverse.shaft3d") is None:
        raise InputError("invert: --model '3d' is not available in this install "
                         "(no inverse.shaft3d): use --model 1d")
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
    _emit(args, report, lambda: _sonic_echo_plots(report, args))
    return 0


def _sonic_echo_plots(report, args) -> list:
    from inverse.plots import plot_report  # matplotlib only when drawing

    return plot_report(report, args.plots)


def _emit(args, report, draw) -> None:
    """Print the report (text, or one JSON object with ``--json``), save it
    (``-o``) and draw its figures (``--plots``, ``draw() -> paths``)."""
    # With --json, stdout is the JSON object alone; where the files went goes to
    # stderr.
    notes = sys.stderr if args.json else sys.stdout
    print(_json_text(report.to_json()) if args.json else str(report))
    if args.output is not None:
        print(f"wrote {report.save(args.output)}", file=notes)
    if args.plots is not None:
        print(f"plots: {', '.join(str(p) for p in draw())}", file=notes)
    sys.stdout.flush()


def _angles(text: str) -> tuple[float, ...]:
    """An argparse type: wire angles ``A[,A...]`` in degrees, each finite and in
    [0, 360), no two the same."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or not all(np.isfinite(v) and 0.0 <= v < 360.0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} must be a comma separated list "
                                         "of angles, each in [0, 360) degrees")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"{text!r} gives one angle twice")
    return values


def _tip_parser(sub) -> None:
    t = sub.add_parser("tip", help="thermal integrity profiling (thermal-wire records)")
    t.add_argument("records", nargs="+", metavar="WIRES",
                   help="CSV (depth_m, wire_1_C, ... [, time_h]) or dshaft HDF5 "
                        "thermal-wire record; several are inverted jointly")
    t.add_argument("--length", type=_positive("m"), required=True,
                   help="as-built length, m (head to toe)")
    t.add_argument("--diameter", type=_positive("m"), required=True,
                   help="nominal diameter, m")
    t.add_argument("--cage-diameter", type=_positive("m"), required=True,
                   help="diameter of the reinforcing cage the wires are tied to, m")
    t.add_argument("--wire-angles", type=_angles, metavar="A[,A...]",
                   help="each wire's angle, degrees counter-clockwise from x, in the "
                        "record's order (default evenly spaced from 0)")
    t.add_argument("--pour-volume", type=_positive("m^3"),
                   help="concrete volume poured, m^3 (practice's anchor)")
    t.add_argument("--mix", metavar="TOML",
                   help="as-designed [mix], [soil] and [site] (placement_temperature, "
                        "air_temperature, h_conv), the inversion's priors")
    t.add_argument("--time-h", type=_positive("h"),
                   help="hours since the pour, for a record without a time_h column")
    t.add_argument("--spacing", type=_positive("m"), default=None,
                   help="lattice spacing of the thermal model, m (default "
                        "min(0.15, D/8))")
    t.add_argument("--noise", type=_positive("C"),
                   help="reading noise, C (default: estimated from the record)")
    t.add_argument("--json", action="store_true", help="print the report as JSON")
    t.add_argument("--plots", metavar="DIR", help="write the report's figures to DIR")
    t.add_argument("-o", "--output", metavar="REPORT",
                   help="save the report (.json, .h5 or .hdf5)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")


def read_mix_file(path) -> tuple:
    """``(Mix | None, Soil | None, site dict)`` from a ``--mix`` TOML file: its
    optional tables ``[mix]`` (``dshaft.thermal.Mix`` fields), ``[soil]``
    (``dshaft.thermal.Soil`` fields) and ``[site]`` (``SITE_KEYS``, as
    ``dshaft.scenes.drilled_shaft`` takes them: degC, degC or {"times" (s),
    "values" (degC)}, W/(m^2 K)). An unknown table or key, or a value out of its
    range, raises ``InputError`` naming the file, the table and the key."""
    path = Path(path)
    where = f"--mix {str(path)!r}"
    data = checks.read_toml(path, f"invert: {where}")
    checks.unknown_keys(f"{where} (tables)", data, MIX_TABLES)
    built = {}
    for name, cls in (("mix", thermal.Mix), ("soil", thermal.Soil)):
        table = data.get(name)
        if table is None:
            built[name] = None
            continue
        if not isinstance(table, dict):
            raise InputError(f"invert: {where} [{name}] must be a table of "
                             f"{cls.__name__} fields")
        try:
            # The keys first, for the closest valid one; then each a number, which
            # Mix and Soil take for granted.
            checks.unknown_keys(f"{where} [{name}]",
                                table, [f.name for f in dataclasses.fields(cls)])
            checks.scalars(**table)
            built[name] = thermal.from_table(cls.__name__, table, f"{where} [{name}]")
        except (TypeError, ValueError) as exc:
            raise InputError(_prefixed(f"{where} [{name}]", exc)) from None
    site = data.get("site", {})
    if not isinstance(site, dict):
        raise InputError(f"invert: {where} [site] must be a table of {SITE_KEYS}")
    checks.unknown_keys(f"{where} [site]", site, SITE_KEYS)
    try:
        _check_site(site)
    except (TypeError, ValueError) as exc:
        raise InputError(_prefixed(f"{where} [site]", exc)) from None
    return built["mix"], built["soil"], site


def _prefixed(where: str, exc: Exception) -> str:
    message = str(exc)
    return message if where in message else f"invert: {where}: {message}"


def _check_site(site: dict) -> None:
    """The limits ``drilled_shaft`` puts on the site's numbers."""
    for name in ("placement_temperature", "h_conv"):
        if name in site:
            checks.scalars(**{name: site[name]})
    if "placement_temperature" in site:
        checks.in_range("placement_temperature", site["placement_temperature"],
                        -10.0, 60.0)
    if "h_conv" in site:
        checks.non_negative("h_conv", site["h_conv"], "W/(m^2 K)")
    if "air_temperature" in site:
        air = site["air_temperature"]
        if not isinstance(air, dict):
            checks.scalars(air_temperature=air)
        air_series(air)


def _check_tip(args) -> None:
    """What the arguments say of the shaft, checked before anything is loaded."""
    if args.cage_diameter >= args.diameter:
        raise InputError(f"invert: --cage-diameter={args.cage_diameter} must be < "
                         f"--diameter={args.diameter} (m): the cage sits inside")
    limit = args.diameter / MIN_NODES_PER_DIAMETER
    if args.spacing is not None and args.spacing > limit:
        raise InputError(f"invert: --spacing={args.spacing} must be <= --diameter / "
                         f"{MIN_NODES_PER_DIAMETER:g} = "
                         f"{args.diameter / MIN_NODES_PER_DIAMETER:.3g} m")
    if args.pour_volume is not None:
        nominal = np.pi * args.diameter**2 / 4.0 * args.length
        low, high = POUR_RANGE
        if not low * nominal <= args.pour_volume <= high * nominal:
            raise InputError(f"invert: --pour-volume={args.pour_volume} must lie in "
                             f"[{low:g}, {high:g}] x the nominal {nominal:.3g} m^3 "
                             "(pi D^2 L / 4): check its unit")


def _check_records(records, args) -> None:
    """The records against each other and against the shaft and the wires."""
    first = records[0]
    for rec in records:
        if len(rec.wires) != len(first.wires):
            raise InputError(f"invert: {rec.source} has {len(rec.wires)} wires, "
                             f"{first.source} {len(first.wires)}: one cage, one set")
        if float(np.max(rec.depth)) > args.length + 1e-9:
            raise InputError(f"invert: {rec.source}: depth {np.max(rec.depth):g} m "
                             f"is below the toe (--length={args.length} m)")
        if rec.times is not None and args.time_h is not None:
            raise InputError(f"invert: --time-h is for records without a time_h "
                             f"column; {rec.source} has its times")
        if rec.times is None and args.time_h is None and len(records) == 1:
            raise InputError(f"invert: {rec.source} has no time_h column: give "
                             "--time-h, the hours since the pour it was read at")
    if len(records) > 1 and any(rec.times is None for rec in records):
        raise InputError("invert: several records are inverted as one shaft read at "
                         "several times: each needs its time_h column")
    if args.wire_angles is not None and len(args.wire_angles) != len(first.wires):
        raise InputError(f"invert: --wire-angles gives {len(args.wire_angles)} "
                         f"angles; {first.source} has {len(first.wires)} wires "
                         f"({', '.join(first.wires)})")


def _tip(args) -> int:
    _check_output(args)
    _check_tip(args)
    mix, soil, site = (read_mix_file(args.mix) if args.mix is not None
                       else (None, None, {}))
    try:  # the inversion's module only when inverting (jax-heavy)
        from inverse.tip import Cage
        from inverse.tip import invert as tip_invert
        from inverse.tip_records import load_tip
    except ModuleNotFoundError as exc:
        if not (exc.name or "").startswith("inverse."):
            raise
        raise InputError(f"invert: tip is not available in this install (no "
                         f"{exc.name})") from None
    records = _load_each(args.records, lambda path: load_tip(path, noise=args.noise))
    _check_records(records, args)
    progress, close = _progress_bar(not args.no_progress)
    try:
        report = tip_invert(
            records if len(records) > 1 else records[0],
            shaft=ShaftPrior(length=args.length, diameter=args.diameter),
            mix=mix, soil=soil, site=site or None,
            cage=Cage(diameter=args.cage_diameter, angles=args.wire_angles),
            pour_volume=args.pour_volume, time_h=args.time_h, spacing=args.spacing,
            progress=progress)
    finally:
        close()
    _emit(args, report, lambda: _tip_plots(report, args))
    return 0


def _progress_bar(enabled: bool):
    """``(progress, close)``: a tqdm bar on stderr fed by ``inverse.tip.invert``'s
    ``progress(iteration, iterations, objective)``, or ``(None, no-op)``."""
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(desc="tip: iterations", file=sys.stderr, leave=False)

    def progress(iteration, iterations, objective) -> None:
        bar.total = int(iterations)
        bar.n = int(iteration)
        bar.set_postfix_str(f"objective {float(objective):.4g}", refresh=False)
        bar.refresh()

    return progress, bar.close


def _tip_plots(report, args) -> list:
    from inverse.tip_plots import plot_tip_report  # matplotlib only when drawing

    return plot_tip_report(report, args.plots, diameter=args.diameter,
                           cage_diameter=args.cage_diameter)


def main(argv: list[str]) -> int:
    """``dshaft invert ARGV``: the exit status (see the module docstring)."""
    args = _parser().parse_args(list(argv))
    if args.method is None:
        raise InputError("invert: choose a method: sonic-echo, tip")
    return _tip(args) if args.method == "tip" else _sonic_echo(args)


COMMAND = Command(name="invert", help="invert sonic-echo or thermal-wire (TIP) records "
                                      "for defects (inverse/)", main=main)
