"""``dshaft batch SITE.toml [--address ADDR] [--workers N] [-o DIR] [--executor
ray|pool]``: run a site file's jobs (``dshaft.site``).

The site file is read and checked first (a bad one: one line, exit 2). Progress
lines go to stderr; the report is ``DIR/site_report.json`` (default DIR:
``<site file stem>_results`` in the current directory). Exit status 0 when every
job is done (or skipped, done before), 1 when some failed (it says how many),
130 when interrupted (finished jobs are kept: run it again to go on).
"""

from __future__ import annotations

import sys
from pathlib import Path

from dshaft.site.runner import run_site
from dshaft.site.spec import read_site


def add_parser(sub) -> None:
    """The ``batch`` subcommand's arguments on the subparsers ``sub``."""
    b = sub.add_parser("batch", help="run a site file's jobs (on Ray, or a local "
                                     "process pool)")
    b.add_argument("site", help="site TOML file: shafts, their records and jobs")
    b.add_argument("-o", "--output", metavar="DIR",
                   help="output folder (default: <site stem>_results)")
    b.add_argument("--workers", metavar="N", type=_workers,
                   help="jobs at once (default: the CPUs of this machine, or of "
                        "the Ray cluster)")
    b.add_argument("--address", metavar="ADDR",
                   help="a running Ray cluster (HEAD:6379); default: a local Ray "
                        "started here")
    b.add_argument("--executor", choices=("auto", "ray", "pool"), default="auto",
                   help="ray, or pool (a local process pool); default auto: Ray "
                        "when it is installed")
    b.add_argument("--no-compile-cache", action="store_true",
                   help="do not share JAX's compilation cache between the workers")


def _workers(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number >= 1")
    return value


def main(args) -> int:
    site = read_site(args.site)
    out = Path(args.output) if args.output else Path(f"{Path(args.site).stem}_results")
    doc = run_site(site, out, executor=args.executor, workers=args.workers,
                   address=args.address, compile_cache=not args.no_compile_cache)
    failed = doc["counts"]["failed"]
    if failed:
        print(f"dshaft: {failed} of {len(doc['jobs'])} jobs failed (their errors are "
              f"in {out / 'site_report.json'})", file=sys.stderr)
        return 1
    return 0
