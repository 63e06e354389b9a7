"""Command line: ``dshaft run | validate | bench | batch``, plus the commands that
installed packages add through the entry-point group ``dshaft.commands``
(calibration adds ``dshaft calibrate``): each entry point is a record with
``name``, ``help`` and ``main(argv) -> int``.

Bad input prints one line (``dshaft: error: ...``) and exits with status 2, with no
traceback; ``validate`` exits 1 when a case fails, ``batch`` when a job failed. x64
is switched on here, at the entry, so that float64 is available; the working dtype
of each command is then an explicit argument (float64, or float32 with
``--float32``).
"""

from __future__ import annotations

import argparse
import sys

import jax

import dshaft
from dshaft import plugins
from dshaft import snapshots as snapshot_io
from dshaft.bench import cli as bench_cli
from dshaft.errors import InputError, SimulationError
from dshaft.scenes.files import read_scene_file
from dshaft.site import cli as site_cli
from dshaft.validation import cli as validation_cli

COMMAND_GROUP = "dshaft.commands"


def _plugins() -> dict:
    """name -> ``plugins.Command`` of every installed package's command (one that
    does not load is an error naming it)."""
    commands = {}
    for ep, cmd in plugins.load(COMMAND_GROUP):
        if isinstance(cmd, Exception):
            raise InputError(f"the command entry point {ep.name} = {ep.value!r} does "
                             f"not load ({type(cmd).__name__}: {cmd})")
        commands[cmd.name] = cmd
    return commands


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2
        raise InputError(message)


def _parser(plugins: dict) -> argparse.ArgumentParser:
    p = _Parser(prog="dshaft", description="Differentiable drilled-shaft simulator")
    p.add_argument("--float32", action="store_true",
                   help="work in float32 (default float64)")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene described in TOML")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("-o", "--output", required=True, help="HDF5 output path")
    r.add_argument("--progress", action="store_true", help="show a progress bar")
    r.add_argument("--snapshots", metavar="EVERY", type=number,
                   help="write the fields for ParaView every EVERY steps (mechanics) "
                        "or seconds (thermal), beside the output as "
                        "<stem>_snapshots.pvd")
    r.add_argument("--snapshot-path", metavar="PATH",
                   help="where the snapshots go instead: a .pvd (VTK XML) or .xmf "
                        "(XDMF + HDF5) path")
    v = sub.add_parser("validate", help="run the validation cases")
    v.add_argument("--json", action="store_true", help="print JSON")
    v.add_argument("--plots", metavar="DIR", help="write validation figures to DIR")
    v.add_argument("--fast", action="store_true", help="the quick variant of each case")
    v.add_argument("--only", metavar="NAME", action="append",
                   help="run only cases whose name starts with NAME (repeatable)")
    b = sub.add_parser("bench", help="benchmarks (see dshaft.bench)")
    b.add_argument("--quick", action="store_true", help="smoke variant, under 2 minutes")
    b.add_argument("--json", action="store_true")
    b.add_argument("--plots", metavar="DIR")
    b.add_argument("--sections", metavar="LIST", help="comma-separated section numbers")
    b.add_argument("--sizes", metavar="LIST", help="particle counts for throughput")
    site_cli.add_parser(sub)
    for name, cmd in plugins.items():
        sub.add_parser(name, help=cmd.help).add_argument("rest", nargs=argparse.REMAINDER)
    return p


def number(text: str):
    """A command-line number: an int when it is whole (a number of steps)."""
    value = float(text)
    return int(value) if value.is_integer() else value


def _run(args) -> int:
    scene, run_kwargs = read_scene_file(args.scene)
    try:
        result = dshaft.run(scene, output=args.output, progress=args.progress,
                            dtype=args.dtype, snapshots=args.snapshots,
                            snapshot_path=args.snapshot_path, **run_kwargs)
    except SimulationError as exc:
        print(f"dshaft: error: {exc}", file=sys.stderr)
        return 1
    if result.interrupted:
        print(f"interrupted: {len(result.times)} samples saved to {args.output}")
        return 130
    print(f"wrote {args.output}: {len(result.times)} samples, dt = {result.dt:.4g} s")
    if "peak_cracking_index" in result.summary:
        _curing_report(result, args.output)
    if args.snapshots is not None:
        print("snapshots: "
              f"{args.snapshot_path or snapshot_io.default_path(args.output)}")
    return 0


def _curing_report(result, output) -> None:
    """The cracking verdict beside the 20 C rule's, and the figures beside the file."""
    from pathlib import Path

    from dshaft.coupling import plots

    s = result.summary
    peak = s["peak_cracking_index"]
    crack = (f"cracks at {s['first_crack_time_h']:.1f} h ({s['broken_bonds']} bonds)"
             if s["cracked"] else "no crack")
    rule = "passes" if s["rule_20C_passed"] else "fails"
    print(f"peak cracking index {peak['value']:.3g} at {peak['time_h']:.1f} h; {crack}; "
          f"max centre-surface difference {s['max_temperature_difference_C']:.1f} C "
          f"(20 C rule {rule})")
    stem = Path(output).with_suffix("")
    for path in plots.save_all(result, stem):
        print(f"figure: {path}")


def main(argv=None) -> int:
    try:
        plugins = _plugins()
        args = _parser(plugins).parse_args(argv)
        jax.config.update("jax_enable_x64", True)
        args.dtype = "float32" if args.float32 else "float64"
        if args.command == "run":
            return _run(args)
        if args.command == "validate":
            return validation_cli.main(args)
        if args.command == "bench":
            return bench_cli.main(args)
        if args.command == "batch":
            return site_cli.main(args)
        if args.command in plugins:
            return plugins[args.command].main(args.rest)
        _parser(plugins).print_help()
        return 2
    except InputError as exc:
        print(f"dshaft: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dshaft: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
