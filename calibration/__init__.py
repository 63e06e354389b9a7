"""calibration: gradient-based calibration of dshaft lattices (issue 4).

Public names: ``targets_from_material``, ``measure_wave_speed``, ``fit_wave_speeds``,
``fit_wave_speeds_batch``, ``fit_restitution``, ``CalibrationDB`` and their result
types. The modules: ``targets`` (continuum speeds), ``wave_speed`` (the specimen
and the differentiable speed estimator), ``optim`` (the one fit step: log space,
bounds, Gauss-Newton, trust region, tolerance), ``fit`` (one target), ``batch``
(many targets in one compiled call), ``restitution`` (contact damping), ``db``
(SQLite store), ``cli``, ``bench`` and ``validation`` (registered with dshaft
through entry points).
"""

from calibration.batch import BatchFit, fit_wave_speeds_batch
from calibration.db import CalibrationDB, CalibrationDBError
from calibration.fit import WaveSpeedFit, fit_wave_speeds
from calibration.restitution import RestitutionFit, fit_restitution
from calibration.targets import Targets, targets_from_material
from calibration.wave_speed import measure_wave_speed

__all__ = [
    "BatchFit", "CalibrationDB", "CalibrationDBError", "RestitutionFit", "Targets",
    "WaveSpeedFit", "fit_restitution", "fit_wave_speeds", "fit_wave_speeds_batch",
    "measure_wave_speed", "targets_from_material",
]
