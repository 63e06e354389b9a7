"""Command line: ``dshaft run | validate | bench | calibrate``.

Bad input prints one line (``dshaft: error: ...``) and exits with status 2, with no
traceback; ``validate`` exits 1 when a case fails.
"""

from __future__ import annotations

import argparse
import sys

from dshaft.errors import InputError, SimulationError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2
        raise InputError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dshaft", description="Differentiable drilled-shaft simulator")
    p.add_argument("--float32", action="store_true",
                   help="run in float32 (default float64 for validate and run)")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("run", help="run a scene described in TOML")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("-o", "--output", required=True, help="HDF5 output path")
    r.add_argument("--progress", action="store_true", help="show a progress bar")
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
    c = sub.add_parser("calibrate", help="calibrate micro-parameters (calibration/)")
    c.add_argument("rest", nargs=argparse.REMAINDER)
    return p


def _run(args) -> int:
    import dshaft
    from dshaft.scenes.files import read_scene_file

    scene, run_kwargs = read_scene_file(args.scene)
    try:
        result = dshaft.run(scene, output=args.output, progress=args.progress, **run_kwargs)
    except SimulationError as exc:
        print(f"dshaft: error: {exc}", file=sys.stderr)
        return 1
    if result.interrupted:
        print(f"interrupted: {len(result.times)} samples saved to {args.output}")
        return 130
    print(f"wrote {args.output}: {len(result.times)} samples, dt = {result.dt:.4g} s")
    return 0


def _calibrate(args) -> int:
    try:
        from calibration.cli import main as calibrate_main
    except ImportError:
        raise InputError("the calibration package is not installed") from None
    return calibrate_main(args.rest)


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        import jax

        if args.command != "bench":
            jax.config.update("jax_enable_x64", not args.float32)
        if args.command == "run":
            return _run(args)
        if args.command == "validate":
            from dshaft.validation.cli import main as validate_main

            return validate_main(args)
        if args.command == "bench":
            from dshaft.bench.sections import main as bench_main

            return bench_main(args)
        if args.command == "calibrate":
            return _calibrate(args)
        _parser().print_help()
        return 2
    except InputError as exc:
        print(f"dshaft: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dshaft: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
