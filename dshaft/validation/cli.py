"""``dshaft validate``: every physical law against an independent reference.

The producers (``dshaft.validation.registry``) run one after the other; each one's
cases are printed as a table row as soon as it finishes, with a progress line
``[k/N] name: n cases in s``, and a summary at the end. ``--json`` prints one JSON
document at the end instead (a list of records with ``case.FIELDS``; progress goes
to stderr). ``--only NAME`` keeps the cases whose name starts with NAME (and runs
only the producers that make one); ``--fast`` the quick variants; ``--plots DIR``
writes figures. Exit status 1 when a case fails.

The working dtype comes from the command line (``args.dtype``, "float32" with
``dshaft --float32 validate``, else "float64") and is passed to every producer.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from dshaft._util import working_dtype
from dshaft.validation import registry
from dshaft.validation.case import Case, Producer, matches

HEADER = (f"{'case':32s} {'value':>14s} {'reference':>14s} {'unit':8s} "
          f"{'rel_error':>10s} {'tol':>9s}  result")

# Called after each producer: (index from 1, number selected, producer, its cases,
# seconds).
Report = Callable[[int, int, Producer, list, float], None]


def row(case: Case) -> str:
    """One line of the table."""
    return (f"{case.name:32s} {case.value:14.6g} {case.reference:14.6g} "
            f"{case.unit:8s} {case.rel_error:10.3g} {case.tolerance:9.3g}  "
            f"{'pass' if case.passed else 'FAIL'}")


def chosen_producers(only: Sequence[str] | None = None) -> list[Producer]:
    """The registered producers that make a case named in ``only`` (all when None)."""
    return [p for p in registry.producers() if p.wanted(only)]


def run_cases(fast: bool = False, plots: str | Path | None = None,
              only: Sequence[str] | None = None, dtype=None,
              report: Report | None = None,
              producers: Sequence[Producer] | None = None) -> list[Case]:
    """Run ``producers`` (default ``chosen_producers(only)``) and return their
    cases, ``only``-filtered, in order.

    ``dtype``: the working float dtype given to every producer (None: float64 when
    jax_enable_x64 is on, else float32). ``report`` is called after each producer.
    """
    dtype = working_dtype(dtype)
    plots = Path(plots) if plots else None
    if plots:
        plots.mkdir(parents=True, exist_ok=True)
    producers = chosen_producers(only) if producers is None else list(producers)
    cases = []
    for k, producer in enumerate(producers, 1):
        start = time.perf_counter()
        made = [c for c in producer(fast, plots, dtype) if matches(c.name, only)]
        if report is not None:
            report(k, len(producers), producer, made, time.perf_counter() - start)
        cases.extend(made)
    return cases


def _printer(rows: TextIO | None, progress: TextIO) -> Report:
    """A ``Report`` writing each case's row to ``rows`` (None: no rows) and a
    progress line to ``progress``, both flushed after each producer."""
    def report(k, total, producer, cases, seconds):
        if rows is not None:
            rows.write("".join(row(c) + "\n" for c in cases))
            rows.flush()
        print(f"[{k}/{total}] {producer.label}: {len(cases)} cases in {seconds:.1f} s",
              file=progress, flush=True)

    return report


def main(args) -> int:
    """``dshaft validate`` (``args``: the parsed ``json``, ``fast``, ``plots``,
    ``only`` and the ``dtype`` name); 0 when every case passes, else 1."""
    start = time.perf_counter()
    dtype = working_dtype(args.dtype)
    producers = chosen_producers(args.only)
    out = sys.stdout
    if args.json:
        report = _printer(None, sys.stderr)
    else:
        print(f"dshaft validate ({np.dtype(dtype).name}, "
              f"{'fast' if args.fast else 'full'}): {len(producers)} producers",
              file=out)
        print(HEADER, file=out, flush=True)
        report = _printer(out, out)
    cases = run_cases(fast=args.fast, plots=args.plots, only=args.only, dtype=dtype,
                      report=report, producers=producers)
    if args.json:
        print(json.dumps([c.record() for c in cases], indent=1), file=out)
    else:
        n_fail = sum(not c.passed for c in cases)
        print(f"{len(cases) - n_fail} passed, {n_fail} failed "
              f"in {time.perf_counter() - start:.1f} s", file=out)
    out.flush()
    return 0 if all(c.passed for c in cases) else 1
