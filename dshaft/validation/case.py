"""The records of ``dshaft validate``: a ``Case`` and the ``Producer`` of cases.

A leaf module (it imports nothing from dshaft), so that the case modules of the core
and of other packages (``calibration.validation``) import it without a circle.

* ``Case``: one measured figure against its reference. ``make_case`` builds it,
  with ``rel_error = |value - reference| / |reference|`` (or ``|value|`` for a zero
  reference) and ``passed = rel_error <= tolerance`` unless given; a non-finite
  value or error fails.
* ``Producer(names, fn)``: ``fn(fast, plots, dtype) -> list[Case]`` runs a group of
  cases that share their simulations; ``names`` lists the cases it makes, so that
  ``dshaft validate --only NAME`` can skip the producers it does not need.
  ``fast`` selects the quick variant, ``plots`` is a directory for figures or None,
  ``dtype`` the working float dtype every ``dshaft.run`` / ``dshaft.relax`` of the
  producer gets.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

# The fields of a case in ``dshaft validate --json`` (the note is left out there).
FIELDS = ("name", "value", "reference", "unit", "rel_error", "tolerance", "passed")


class Case(NamedTuple):
    """One validation case: ``value`` against ``reference`` (both in ``unit``)."""

    name: str
    value: float
    reference: float
    unit: str
    rel_error: float
    tolerance: float
    passed: bool
    note: str = ""

    def record(self) -> dict:
        """The JSON record of ``dshaft validate --json``: the ``FIELDS``."""
        return {key: getattr(self, key) for key in FIELDS}


def make_case(name: str, value: float, reference: float, unit: str, tolerance: float,
              rel_error: float | None = None, passed: bool | None = None,
              note: str = "") -> Case:
    """One validation case. ``rel_error`` defaults to |value - ref| / |ref| (|value|
    when ref = 0); ``passed`` defaults to ``rel_error <= tolerance`` with a finite
    error (a ratio case passes its own test and gives ``passed``)."""
    value = float(value)
    reference = float(reference)
    if rel_error is None:
        rel_error = abs(value - reference) / abs(reference) if reference else abs(value)
    rel_error = float(rel_error)
    if passed is None:
        passed = math.isfinite(rel_error) and rel_error <= tolerance
    return Case(name, value, reference, unit, rel_error, float(tolerance),
                bool(passed), note)


ProducerFn = Callable[[bool, "Path | None", Any], "list[Case]"]


def matches(name: str, only: Sequence[str] | None) -> bool:
    """Whether a case ``name`` starts with one of the ``only`` prefixes (every name
    matches when ``only`` is empty)."""
    return not only or any(name.startswith(o) for o in only)


class Producer(NamedTuple):
    """A function making the cases ``names``: ``fn(fast, plots, dtype)``."""

    names: tuple[str, ...]
    fn: ProducerFn

    @property
    def label(self) -> str:
        """The function's name, for progress lines."""
        return getattr(self.fn, "__name__", repr(self.fn))

    def wanted(self, only: Sequence[str] | None) -> bool:
        """Whether any of its cases starts with one of the ``only`` prefixes (all
        producers are wanted when ``only`` is empty)."""
        return any(matches(n, only) for n in self.names) if only else True

    def __call__(self, fast: bool, plots: Path | None, dtype: Any) -> list[Case]:
        return self.fn(fast, plots, dtype)


def is_double(dtype: Any) -> bool:
    """True for a float64 working dtype (a numpy/jax dtype or its name): the cases
    whose reachable accuracy is the precision's round-off set their tolerance on it."""
    return np.dtype(dtype) == np.float64
