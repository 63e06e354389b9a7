"""The validation case record (a leaf: every module with validation cases imports it)."""

from __future__ import annotations

import math

FIELDS = ("name", "value", "reference", "unit", "rel_error", "tolerance", "passed")


def make_case(name: str, value: float, reference: float, unit: str, tolerance: float,
              rel_error: float | None = None, passed: bool | None = None,
              note: str = "") -> dict:
    """One validation case. ``rel_error`` defaults to |value - ref| / |ref|;
    ``passed`` defaults to rel_error <= tolerance (a ratio case passes its own test)."""
    value = float(value)
    reference = float(reference)
    if rel_error is None:
        rel_error = abs(value - reference) / abs(reference) if reference else abs(value)
    rel_error = float(rel_error)
    if passed is None:
        passed = math.isfinite(rel_error) and rel_error <= tolerance
    return {
        "name": name,
        "value": value,
        "reference": reference,
        "unit": unit,
        "rel_error": rel_error,
        "tolerance": float(tolerance),
        "passed": bool(passed),
        "note": note,
    }
