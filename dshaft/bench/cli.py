"""``dshaft bench``: run the registered sections and print (or ``--json``) them.

Every number is measured in this run (``timing.best_of``); each section states its
method in the output. Peers (LAMMPS, jax-md) are optional (``pip install .[bench]``);
a missing one is reported as skipped. A failing section or sub-table is reported
as failed, the others still run, and the exit status is 1.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence

import jax

from dshaft.bench import report
from dshaft.bench.registry import Section, sections
from dshaft.errors import InputError

Plan = list[tuple[str, Section | None, list[Section]]]


def _sizes(text: str | None) -> list[int] | None:
    if not text:
        return None
    try:
        sizes = [int(float(s)) for s in text.split(",")]
    except ValueError:
        raise InputError(f"--sizes={text!r} must be comma-separated integers") from None
    if any(s < 4 for s in sizes):
        raise InputError("--sizes: each particle count must be >= 4")
    return sizes


def plan(found: Sequence[Section], wanted: str | None) -> Plan:
    """(parent key, its section or None, its sub-tables to run) in report order.

    ``wanted``: comma-separated keys; a section's key brings its sub-tables, a
    "PARENT.NAME" key runs that sub-table alone; None runs everything."""
    keys = [k.strip() for k in wanted.split(",")] if wanted else None
    known = {s.key for s in found}
    for k in keys or ():
        if k not in known:
            tops = ", ".join(s.key for s in found if "." not in s.key)
            raise InputError(f"--sections: unknown section {k!r}; use {tops} "
                             "(or PARENT.NAME for one sub-table)")
    out: dict[str, tuple[Section | None, list[Section]]] = {}
    for s in found:
        parent, _, name = s.key.partition(".")
        take = keys is None or s.key in keys or (bool(name) and parent in keys)
        if not take:
            continue
        top, subs = out.get(parent, (None, []))
        out[parent] = (top, subs + [s]) if name else (s, subs)
    return [(key, top, subs) for key, (top, subs) in out.items()]


def _run_one(section: Section, quick: bool):
    try:
        return section.run(quick)
    except Exception as exc:  # one failing section must not hide the others
        return {"failed": f"{type(exc).__name__}: {exc}"}


def run_plan(steps: Plan, quick: bool, printing: bool) -> dict:
    """{parent key: result} with each sub-table as ``result[NAME] = {"results":
    ...}`` (or {"failed": ...}) and ``section_seconds`` per parent."""
    results = {}
    for key, top, subs in steps:
        t0 = time.perf_counter()
        res = _run_one(top, quick) if top is not None else {}
        if not isinstance(res, dict):
            res = {"rows": res}
        for sub in subs:
            value = _run_one(sub, quick)
            name = sub.key.partition(".")[2]
            res[name] = value if isinstance(value, dict) and "failed" in value else {
                "results": value}
        res["section_seconds"] = time.perf_counter() - t0
        results[key] = res
        if printing:
            title = top.title if top is not None else subs[0].title
            report.print_section(key, title, res)
            sys.stdout.flush()
    return results


def _failed(res: dict) -> bool:
    return "failed" in res or any(isinstance(v, dict) and "failed" in v
                                  for v in res.values())


def main(args) -> int:
    """Entry point of ``dshaft bench`` (``args``: quick, json, plots, sections,
    sizes as parsed by ``dshaft.cli``); returns the exit status."""
    # The bench's one precision switch: every section below names its dtype, and
    # float32 runs cast their inputs.
    jax.config.update("jax_enable_x64", True)
    quick = bool(getattr(args, "quick", False))
    printing = not getattr(args, "json", False)
    steps = plan(sections(_sizes(getattr(args, "sizes", None))),
                 getattr(args, "sections", None))
    results = {"device": str(jax.devices()[0]), "quick": quick}
    t_start = time.perf_counter()
    results.update(run_plan(steps, quick, printing))
    results["total_seconds"] = time.perf_counter() - t_start
    if getattr(args, "plots", None):
        results["plots"] = report.plots(results, args.plots)
    if printing:
        print(f"\ntotal {results['total_seconds']:.1f} s on {results['device']}")
    else:
        print(json.dumps(results, indent=1, default=str))
    return 1 if any(_failed(results[key]) for key, _, _ in steps) else 0
