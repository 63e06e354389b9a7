"""``dshaft validate``: every physical law against an independent reference.

A *producer* is a function ``producer(fast: bool, plots: Path | None) -> list[dict]``
returning cases made by ``make_case``. Producers come from this package's core
(``dshaft.validation_cases``), the thermal model (``dshaft.thermal.validation``)
and, when installed, ``calibration.validation``; each exports ``PRODUCERS``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from dshaft.validation import registry
from dshaft.validation.case import FIELDS

def producers():
    return registry.producers()


def run_cases(fast: bool = False, plots=None, only=None) -> list[dict]:
    plots = Path(plots) if plots else None
    if plots:
        plots.mkdir(parents=True, exist_ok=True)
    cases = []
    for producer in producers():
        names = getattr(producer, "case_names", None)
        if only and names and not any(n.startswith(o) for n in names for o in only):
            continue
        cases.extend(producer(fast, plots))
    if only:
        cases = [c for c in cases if any(c["name"].startswith(o) for o in only)]
    return cases


def _table(cases) -> str:
    lines = [f"{'case':32s} {'value':>14s} {'reference':>14s} {'unit':8s} "
             f"{'rel_error':>10s} {'tol':>9s}  result"]
    for c in cases:
        lines.append(
            f"{c['name']:32s} {c['value']:14.6g} {c['reference']:14.6g} {c['unit']:8s} "
            f"{c['rel_error']:10.3g} {c['tolerance']:9.3g}  "
            f"{'pass' if c['passed'] else 'FAIL'}"
        )
    return "\n".join(lines)


def main(args) -> int:
    import jax

    start = time.perf_counter()
    cases = run_cases(fast=args.fast, plots=args.plots, only=args.only)
    dtype = "float64" if jax.config.jax_enable_x64 else "float32"
    if args.json:
        print(json.dumps([{k: c[k] for k in FIELDS} for c in cases], indent=1))
    else:
        print(f"dshaft validate ({dtype}, {'fast' if args.fast else 'full'}): "
              f"{len(cases)} cases")
        print(_table(cases))
        n_fail = sum(not c["passed"] for c in cases)
        print(f"{len(cases) - n_fail} passed, {n_fail} failed "
              f"in {time.perf_counter() - start:.1f} s")
    sys.stdout.flush()
    return 0 if all(c["passed"] for c in cases) else 1
