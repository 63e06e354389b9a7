"""Validation cases of the calibration package for ``dshaft validate``.

- ``calibration_p_wave``: kn fitted by gradients to a P-wave speed along [100] of a
  central-spring lattice (ks = 0), against the analytic ``kn = m (c_p/d)^2``
  (PHYSICS.md 2: ``c_p = d sqrt((kn + ks)/m)`` along [100]).
- ``calibration_restitution_linear``: the damping ratio fitted to e = 0.3 for a
  linear spring-dashpot against the closed form (5.28).
- ``calibration_independent_p`` / ``_s`` (full runs only): a C30/37-like concrete
  calibrated along [111] with rotations, then re-measured on a specimen twice as
  long by time of flight (``time_of_flight_speed``: ``dshaft.run`` records, peak of
  the layer energy with parabolic interpolation, least-squares line of arrival
  time against distance over five receiver layers), not by the optimised moment
  estimator. Tolerances 0.5 % (P) and 1 % (S).
- ``calibration_restitution_hertz`` (full runs): e at the fitted damping, 0.5 %.

``PRODUCERS`` (``Producer(names, fn)``, ``fn(fast, plots, dtype)``) is registered
with ``dshaft validate`` through the entry point ``calibration`` of the group
``dshaft.validation`` (pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import dshaft
from calibration import wave_speed as ws
from calibration.fit import WaveSpeedFit, fit_wave_speeds
from calibration.restitution import fit_restitution
from calibration.targets import targets_from_material
from dshaft.mechanics.simulator import expected_path
from dshaft.validation.case import Case, Producer, make_case


def time_of_flight_speed(fit: WaveSpeedFit, mode: str = "p", width: float = 48.0,
                         n_receivers: int = 5, *, dtype) -> float:
    """Speed (m/s) of a fitted lattice by time of flight on a long specimen.

    The specimen is ``wave_speed.build_specimen`` with pulse width ``width`` d
    (twice the fit's default); the record comes from ``dshaft.run`` with its own
    automatic time step, every step recorded, in ``dtype``; the arrival time at
    each of ``n_receivers`` layers between z0 + W and z0 + 2 W is the peak of the layer's energy ``sum v^2`` (parabolic
    interpolation), and the speed is the inverse slope of the least-squares line
    through (z, t).
    """
    shear = fit.ks > 0
    spec = ws.build_specimen(float(fit.spacing), fit.orientation, fit.kind, mode,
                             bool(shear), bool(fit.rotations), float(width))
    scene = spec.scene.with_params(mass=fit.mass, kn=fit.kn, ks=fit.ks)
    ref = scene.config.reference[:, 2]
    levels = np.unique(np.round(ref / fit.spacing, 6)) * fit.spacing
    z0 = 2.5 * spec.width
    layers, heights = [], []
    for target in np.linspace(z0 + spec.width, z0 + 2.0 * spec.width, n_receivers):
        level = levels[np.argmin(np.abs(levels - target))]
        layers.append(np.nonzero(np.abs(ref - level) < 1e-6 * fit.spacing)[0])
        heights.append(level)
    nodes = np.concatenate(layers)
    c_guess = fit.cp if mode == "p" else fit.cs
    duration = 2.9 * spec.width / c_guess
    with expected_path():  # a [111] specimen with shear springs: generic by design
        result = dshaft.run(scene, duration=duration, receivers={"velocity": nodes},
                            sample_every=1, dtype=dtype)
    v = np.asarray(result.receivers["velocity"])[:, :, spec.component]
    times = np.asarray(result.times)
    arrivals, start = [], 0
    for layer in layers:
        energy = np.sum(v[:, start:start + len(layer)] ** 2, axis=1)
        start += len(layer)
        i = int(np.clip(np.argmax(energy), 1, len(energy) - 2))
        y0, y1, y2 = energy[i - 1], energy[i], energy[i + 1]
        shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2)
        arrivals.append(times[i] + shift * (times[i + 1] - times[i]))
    slope = np.polyfit(np.asarray(heights), np.asarray(arrivals), 1)[0]
    return float(1.0 / slope)


def p_wave_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """kn fitted to c_p along [100] of a central-spring lattice against m (c_p/d)^2."""
    spacing, density, cp = 0.05, 2400.0, 4000.0
    fit = fit_wave_speeds(cp, None, spacing=spacing, density=density,
                          orientation="100", ks=0.0, tol=1e-5,
                          width=24.0 if fast else 32.0, dtype=dtype)
    analytic = fit.mass * (cp / spacing) ** 2
    return [make_case("calibration_p_wave", fit.kn, analytic, "N/m", 5e-3,
                      note=f"{fit.iterations} iterations, {fit.simulations} simulations")]


def restitution_linear_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The linear damping ratio fitted to e = 0.3 against the closed form (5.28)."""
    fit = fit_restitution(0.3, contact="linear", kn=1e5, sweep=(),
                          steps_per_contact=1000 if fast else 4000, dtype=dtype)
    return [make_case("calibration_restitution_linear", fit.damping,
                      fit.closed_form_damping, "-", 1e-3,
                      note=f"e = {fit.restitution:.6f}, {fit.simulations} simulations")]


def independent_case(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Full runs only: a [111] fit with rotations re-measured by time of flight on
    a specimen twice as long, and the Hertz restitution at its fitted damping."""
    if fast:
        return []
    t = targets_from_material(32e9, 0.2, 2400.0)
    fit = fit_wave_speeds(t.cp, t.cs, spacing=0.05, density=2400.0, orientation="111",
                          rotations=True, tol=1e-3, dtype=dtype)
    cp = time_of_flight_speed(fit, "p", dtype=dtype)
    cs = time_of_flight_speed(fit, "s", dtype=dtype)
    hertz = fit_restitution(0.3, contact="hertz", sweep=(), dtype=dtype)
    return [
        make_case("calibration_independent_p", cp, t.cp, "m/s", 5e-3),
        make_case("calibration_independent_s", cs, t.cs, "m/s", 1e-2),
        make_case("calibration_restitution_hertz", hertz.restitution, 0.3, "-", 5e-3),
    ]


PRODUCERS = [
    Producer(("calibration_p_wave",), p_wave_case),
    Producer(("calibration_restitution_linear",), restitution_linear_case),
    Producer(("calibration_independent_p", "calibration_independent_s",
              "calibration_restitution_hertz"), independent_case),
]
