"""calibration: gradient-based calibration of dshaft lattices (issue 4).

Public names: ``targets_from_material``, ``measure_wave_speed``, ``fit_wave_speeds``,
``fit_wave_speeds_batch``, ``fit_restitution``, ``CalibrationDB``. They load on first
use, so that ``dshaft calibrate list`` and database access do not import JAX.
"""

_NAMES = {
    "targets_from_material": "calibration.targets",
    "Targets": "calibration.targets",
    "measure_wave_speed": "calibration.wave_speed",
    "fit_wave_speeds": "calibration.fit",
    "fit_wave_speeds_batch": "calibration.fit",
    "WaveSpeedFit": "calibration.fit",
    "BatchFit": "calibration.fit",
    "fit_restitution": "calibration.restitution",
    "RestitutionFit": "calibration.restitution",
    "CalibrationDB": "calibration.db",
    "CalibrationDBError": "calibration.db",
}

__all__ = list(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        import importlib

        return getattr(importlib.import_module(_NAMES[name]), name)
    raise AttributeError(f"module 'calibration' has no attribute {name!r}")
