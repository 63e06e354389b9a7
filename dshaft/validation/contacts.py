"""Validation cases of the unbonded contact laws (``dshaft validate``).

``PRODUCERS`` holds ``Producer(names, fn)`` records, ``fn(fast, plots, dtype)``
(see ``dshaft.validation.case``); references come from
``dshaft.validation.reference``.

* ``hertz_contact_time``: duration of an elastic head-on Hertz collision of two equal
  spheres (``dshaft.scenes.binary_collision``) against Hertz theory,
  ``t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)`` (Johnson 1985, sec. 11.4; v is the
  relative impact speed, m* the reduced mass).
* ``restitution_linear``: restitution of a damped linear spring-dashpot collision
  (damping from seed eq. 5.28) against the requested e.

Both run ``dshaft.run`` with an explicit step of ``t_c / steps`` (the automatic step,
half the critical one, resolves a contact in only ~3 steps), record every step, and
locate the end of contact by linear interpolation of the overlap between samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import dshaft
from dshaft.validation import plots as draw
from dshaft.validation.case import Case, Producer, make_case
from dshaft.validation.reference import hertz_contact_time, linear_contact_time

# Steps per contact duration: the full and the fast variant.
STEPS_PER_CONTACT = {False: 2000, True: 400}


def collision_record(scene, dt: float, duration: float, dtype):
    """(times (n,), overlap (n,) m, relative velocity (n,) m/s) of a binary collision,
    every step of ``dt`` s recorded over ``duration`` s in ``dtype``.

    Overlap ``2 R - (z_1 - z_0)``; relative velocity ``v_1z - v_0z`` (negative while
    approaching).
    """
    result = dshaft.run(
        scene,
        duration=duration,
        dt=dt,
        receivers={"position": [0, 1], "velocity": [0, 1]},
        sample_every=1,
        dtype=dtype,
    )
    times = np.asarray(result.times)
    z = np.asarray(result.receivers["position"])[:, :, 2]
    vz = np.asarray(result.receivers["velocity"])[:, :, 2]
    overlap = 2.0 * float(scene.config.radius[0]) - (z[:, 1] - z[:, 0])
    return times, overlap, vz[:, 1] - vz[:, 0]


def contact_end(times: np.ndarray, overlap: np.ndarray) -> tuple[float, int]:
    """(time at which the overlap returns to zero, index of the first sample after).

    The collision starts touching at t = 0; the end is interpolated linearly between
    the last positive and the first non-positive sample.
    """
    after = np.nonzero((overlap[1:] <= 0.0) & (overlap[:-1] > 0.0))[0]
    if after.size == 0:
        return float("nan"), len(times) - 1
    k = int(after[0])
    frac = overlap[k] / (overlap[k] - overlap[k + 1])
    return float(times[k] + frac * (times[k + 1] - times[k])), k + 1


def measure_hertz_contact_time(
    fast: bool, radius=0.01, density=2500.0, velocity=1.0, youngs=7e10, poisson=0.22,
    *, dtype,
) -> tuple[float, float]:
    """(measured, theoretical) contact time, s, of an elastic Hertz collision."""
    scene = dshaft.scenes.binary_collision(
        radius=radius,
        density=density,
        velocity=velocity,
        contact="hertz",
        youngs=youngs,
        poisson=poisson,
        restitution=1.0,
    )
    t_c = hertz_contact_time(radius, density, velocity, youngs, poisson)
    dt = t_c / STEPS_PER_CONTACT[fast]
    times, overlap, _ = collision_record(scene, dt, 1.1 * t_c, dtype)
    return contact_end(times, overlap)[0], t_c


def measure_linear_restitution(
    fast: bool, restitution=0.5, radius=0.01, density=2500.0, velocity=1.0, kn=1e5,
    *, dtype,
) -> float:
    """Measured restitution ``-v_rel(after) / v_rel(before)`` of a linear collision."""
    scene = dshaft.scenes.binary_collision(
        radius=radius,
        density=density,
        velocity=velocity,
        contact="linear",
        kn=kn,
        restitution=restitution,
    )
    mass = float(np.asarray(scene.params["mass"]))
    t_c = linear_contact_time(kn, mass, float(np.asarray(scene.params["damping"])))
    dt = t_c / STEPS_PER_CONTACT[fast]
    times, overlap, v_rel = collision_record(scene, dt, 1.2 * t_c, dtype)
    _, after = contact_end(times, overlap)
    return float(v_rel[after] / -v_rel[0])


def hertz_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Case ``hertz_contact_time``: binary Hertz collision duration vs theory."""
    measured, t_c = measure_hertz_contact_time(fast, dtype=dtype)
    if plots is not None:
        scene = dshaft.scenes.binary_collision(contact="hertz", restitution=1.0)
        times, overlap, _ = collision_record(scene, t_c / 400, 1.1 * t_c, dtype)
        draw.hertz_overlap(plots / "hertz_contact_time.png", times, overlap, t_c)
    # 2.868 is the constant rounded to 4 figures (2.86823...): 8e-5 of the error.
    return [make_case("hertz_contact_time", measured, t_c, "s", 5e-4)]


def restitution_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Case ``restitution_linear``: measured e of a linear spring-dashpot, e = 0.5."""
    requested = 0.5
    measured = measure_linear_restitution(fast, restitution=requested, dtype=dtype)
    # First order in dt (the dashpot sees the half-step velocity): 1.7e-3 at 400
    # steps per contact, 3.4e-4 at 2000.
    return [make_case("restitution_linear", measured, requested, "-", 3e-3)]


PRODUCERS = [
    Producer(("hertz_contact_time",), hertz_cases),
    Producer(("restitution_linear",), restitution_cases),
]
