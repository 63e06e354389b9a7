"""Eager input checks: each error names the field, the value and the limit."""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path

import numpy as np

from dshaft.errors import InputError


def _values(value):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{value!r} is not a number") from None
    if arr.size == 0:
        raise InputError(f"{value!r} is empty; a number is needed")
    return arr


def _first(arr, bad) -> float:
    """The first offending value, as a Python float (its repr is the number)."""
    return float(arr[bad].flat[0]) if arr.ndim else float(arr)


def positive(name: str, value, unit: str = "") -> None:
    arr = _values(value)
    bad = ~(arr > 0) | ~np.isfinite(arr)
    if np.any(bad):
        shown = _first(arr, bad)
        raise InputError(f"{name}={shown!r} must be a finite number > 0{unit and ' ' + unit}")


def non_negative(name: str, value, unit: str = "") -> None:
    at_least(name, value, 0.0, unit)


def at_least(name: str, value, low: float, unit: str = "") -> None:
    """Every value finite and >= ``low`` (in ``unit``)."""
    arr = _values(value)
    bad = ~(arr >= low) | ~np.isfinite(arr)
    if np.any(bad):
        shown = _first(arr, bad)
        raise InputError(
            f"{name}={shown!r} must be a finite number >= {low:g}{unit and ' ' + unit}")


def in_range(name, value, low, high, low_open=False, high_open=False) -> None:
    arr = _values(value)
    lo_ok = arr > low if low_open else arr >= low
    hi_ok = arr < high if high_open else arr <= high
    if not np.all(lo_ok & hi_ok):
        lb = "(" if low_open else "["
        rb = ")" if high_open else "]"
        shown = _first(arr, ~(lo_ok & hi_ok))
        raise InputError(f"{name}={shown!r} must lie in {lb}{low}, {high}{rb}")


def restitution(value, name: str = "restitution") -> None:
    in_range(name, value, 0.0, 1.0, low_open=True)


def choice(name: str, value, options) -> None:
    if value not in options:
        close = difflib.get_close_matches(str(value), [str(o) for o in options], n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError(
            f"{name}={value!r} is not one of {', '.join(map(repr, options))}{hint}"
        )


def unknown_keys(where: str, given, valid) -> None:
    """Raise for the first key of ``given`` not in ``valid``, suggesting the closest."""
    for key in given:
        if key not in valid:
            close = difflib.get_close_matches(key, list(valid), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(f"unknown key {key!r} in {where}{hint}")


def scalars(**values) -> None:
    """Each value must be one finite real number (not a bool, string or sequence)."""
    for name, value in values.items():
        try:
            ok = (not isinstance(value, (bool, str))
                  and np.ndim(value) == 0 and np.isfinite(float(value)))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            raise InputError(f"{name}={value!r} must be one finite number")


def read_toml(path, where: str) -> dict:
    """The parsed TOML file at ``path``; ``where`` names it in the errors (``"site
    file 'a.toml'"``): a missing file or one that is not TOML raises
    ``InputError``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{where} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{where} is not valid TOML ({exc})") from None
