"""How packages beside the core plug into it: entry points, read in one place.

A package (calibration, later inverse) declares, in its ``pyproject.toml``, entry
points in the groups ``dshaft.validation`` (a list of ``Producer``),
``dshaft.bench`` (a list of ``Section``) and ``dshaft.commands`` (a ``Command``).
The core never imports such a package by name. A leaf module.
"""

from __future__ import annotations

import importlib.metadata
from typing import Any, Callable, NamedTuple


class Command(NamedTuple):
    """A ``dshaft NAME ...`` subcommand an installed package adds."""

    name: str
    help: str
    main: Callable[[list[str]], int]  # argv after NAME -> exit status


def load(group: str) -> list[tuple[Any, Any]]:
    """(entry point, what it names) for each entry point of ``group``, in name order.

    An entry point installed twice (an editable and a regular install) counts once.
    One that fails to load comes back with the exception in place of its object,
    for the caller to raise or report."""
    found, seen = [], set()
    eps = importlib.metadata.entry_points(group=group)
    for ep in sorted(eps, key=lambda e: (e.name, e.value)):
        if ep.value in seen:
            continue
        seen.add(ep.value)
        try:
            found.append((ep, ep.load()))
        except Exception as exc:  # handed to the caller, which decides
            found.append((ep, exc))
    return found
