"""Thermal validation cases for ``dshaft validate`` (PHYSICS.md section 3).

Each reference comes from ``dshaft.validation.reference``, computed independently
of the network (closed forms, quadrature, Fourier series); nothing is copied from a
previous run. Producers are ``fn(fast, plots, dtype)`` (``dshaft.validation.case``).

- ``thermal_adiabatic_final``: rise ``H_u C_c alpha_u/(rho c)`` = 57.5 K.
- ``thermal_adiabatic_transient``: time at which t_e = 24 h, against the quadrature
  ``t = int_0^{t_e} exp(-(E/R)(1/T_r - 1/T(s))) ds`` with
  ``T(s) = T_0 + dT_max exp(-(tau/s)^beta)`` (adiabatic: T is a function of t_e);
  ``..._temperature``: T at that moment.
- ``thermal_slab_generation_24h/_168h``: T(L/2) against the Fourier series.
- ``thermal_semi_infinite``: ``T_s + (T_i - T_s) erf(x / (2 sqrt(alpha t)))``.
- ``thermal_fcc_isotropy_100/_110/_111``: decay rate of a sinusoidal field against
  ``alpha |k|^2``.
- ``thermal_energy_balance``: |stored - generated - boundary| / stored, default shaft.
- ``thermal_cylinder_convection_fo02/_fo05/_fo10``: the centre of a long cylinder
  cooling by convection (Bi = 5), theta/theta_i at Fo = 0.2, 0.5, 1, against the
  Bessel series (``reference.cylinder_cooling``); ``thermal_cylinder_generation_*``
  the same cylinder generating heat from the ambient (``cylinder_generation``); both
  at 10 nodes per radius with cut cells (``dshaft.thermal.cut_cells``); the full run
  adds ``..._r05/_r10/_r15/_r20``, the worst of the three errors per level (the
  mesh-convergence table, staircase in the notes).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

import dshaft
from dshaft.scenes.thermal import adiabatic_block, periodic_block
from dshaft.thermal import hydration
from dshaft.thermal.config import initial_state
from dshaft.thermal.step import critical_dt
from dshaft.validation import plots as draw
from dshaft.validation import reference
from dshaft.validation.case import Case, Producer, is_double, make_case

HOUR = reference.HOUR
# A uniform field: k plays no part, and a tiny k lifts the dt limit.
ADIABATIC_MIX = dict(binder=400.0, H_u=460e3, alpha_u=0.75, tau=15 * HOUR, beta=0.75,
                     E=40e3, heat_capacity=2.4e6, reference_temperature=20.0,
                     k_u=1e-9)


def _crossing(times, alpha, temp, target):
    """(time, temperature) at which the hydration ``alpha`` first reaches
    ``target``, interpolated linearly between samples."""
    k = int(np.searchsorted(alpha, target))
    w = (target - alpha[k - 1]) / (alpha[k] - alpha[k - 1])
    return (times[k - 1] + w * (times[k] - times[k - 1]),
            temp[k - 1] + w * (temp[k] - temp[k - 1]))


def adiabatic_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Adiabatic curing of a uniform block: final rise and the time t_e = 24 h."""
    mix = ADIABATIC_MIX
    scene = adiabatic_block(hydration.Mix(**mix), placement_temperature=20.0)
    final = dshaft.run(scene, duration=1e10, sample_every=1e8, dt=1e8, dtype=dtype)
    rise = float(np.asarray(final.probes["temperature"])[-1, 0]) - 20.0
    rise_ref = reference.adiabatic_rise(mix["H_u"], mix["binder"], mix["alpha_u"],
                                        mix["heat_capacity"])
    every = 120.0 if fast else 30.0
    res = dshaft.run(scene, duration=16 * HOUR, sample_every=every, dt=every,
                     dtype=dtype)
    times = np.asarray(res.times)
    temp = np.asarray(res.probes["temperature"])[:, 0]
    # alpha(t_e = 24 h) = alpha_u exp(-(tau / t_e)^beta)
    target = mix["alpha_u"] * math.exp(-((15 / 24) ** mix["beta"]))
    t_cross, t_cross_temp = _crossing(times, np.asarray(res.probes["hydration"])[:, 0],
                                      temp, target)
    t_ref, temp_ref = reference.adiabatic_time_at_age(
        24 * HOUR, t0=20.0, rise=rise_ref, tau=mix["tau"], beta=mix["beta"],
        energy=mix["E"], t_ref=mix["reference_temperature"])
    if plots:
        draw.xy(plots / "thermal_adiabatic.png", times / HOUR, [temp], ["lattice"],
                "time (h)", "temperature (C)", ref=(t_ref / HOUR, temp_ref))
    return [
        make_case("thermal_adiabatic_final", rise, rise_ref, "K", 5e-4,
                  note="300-year run (1e10 s); residual 1 - alpha/alpha_u ~ 1e-5"),
        make_case("thermal_adiabatic_transient", t_cross / HOUR, t_ref / HOUR, "h",
                  3e-3, note=f"explicit Euler, dt = {res.dt:.0f} s "
                             "(error first order in dt)"),
        make_case("thermal_adiabatic_transient_temperature", t_cross_temp, temp_ref,
                  "C", 1e-3),
    ]


def slab_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The 2 m slab with uniform generation: T(L/2) at 24 h and 168 h, T(L/4) at
    24 h."""
    scene = dshaft.scenes.thermal_slab(spacing=0.04 if fast else 0.02)
    unit = scene.config.grid.unit
    lo = math.floor(0.5 / unit + 1e-9) * unit  # L/4 lies between two layers
    res = dshaft.run(scene, duration=168 * HOUR, sample_every=6 * HOUR,
                     probes=[(0.0, 0.0, 1.0), (0.0, 0.0, lo), (0.0, 0.0, lo + unit)],
                     dtype=dtype)
    times = np.asarray(res.times)
    temp = np.asarray(res.probes["temperature"])
    cases = []
    for hours in (24, 168):
        k = int(np.argmin(np.abs(times - hours * HOUR)))
        exact = reference.slab_temperature(1.0, hours * HOUR)
        cases.append(make_case(f"thermal_slab_generation_{hours}h", temp[k, 0],
                               exact, "K", 1e-3))
    k24 = int(np.argmin(np.abs(times - 24 * HOUR)))
    w = (0.5 - lo) / unit
    quarter = (1 - w) * temp[k24, 1] + w * temp[k24, 2]
    cases.append(make_case("thermal_slab_generation_quarter_24h", quarter,
                           reference.slab_temperature(0.5, 24 * HOUR), "K", 1e-3))
    if plots:
        ref = [reference.slab_temperature(1.0, t) for t in times]
        draw.xy(plots / "thermal_slab.png", times / HOUR, [temp[:, 0], ref],
                ["lattice T(L/2)", "Fourier series"], "time (h)", "T rise (K)")
    return cases


def semi_infinite_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """A 1 m slab cooled from 30 C by a 10 C face: T at 0.1 m after 6 h."""
    layers = 70 if fast else 140
    scene = dshaft.scenes.thermal_slab(thickness=1.0, spacing=math.sqrt(2) / layers,
                                       conductivity=2.0, density=2400.0,
                                       specific_heat=1000.0, heat_rate=0.0,
                                       face_temperature=10.0, initial_temperature=30.0)
    res = dshaft.run(scene, duration=6 * HOUR, sample_every=6 * HOUR,
                     probes=[(0.0, 0.0, 0.1)], dtype=dtype)
    ref = reference.semi_infinite_temperature(0.1, 6 * HOUR, 2.0 / 2.4e6, 10.0, 30.0)
    return [make_case("thermal_semi_infinite", float(np.asarray(
        res.probes["temperature"])[-1, 0]), ref, "C", 2e-3)]


def isotropy_rate(direction, cells: int, spacing: float = 0.05, k: float = 2.0,
                  rho_c: float = 2.4e6, *, dtype) -> tuple[float, float]:
    """(measured decay rate, alpha |k|^2), 1/s, of sin(k.x) with k along
    ``direction`` in a periodic cube of ``cells`` cubic cells of spacing ``spacing`` m.

    The run decays the field to ~exp(-0.5) in steps of a tenth of the critical step;
    the amplitude is the projection of the final field on the initial one.
    """
    length = cells * math.sqrt(2) * spacing
    wave = 2 * math.pi / length * np.asarray(direction, float)
    scene = periodic_block(cells, spacing, k, rho_c,
                           temperature_fn=lambda p: np.sin(p @ wave))
    rate_ref = reference.sine_decay_rate(k, rho_c, wave)
    h_crit = critical_dt(scene.config, scene.params, dtype)
    n_sub = max(1, int(round(0.5 / (rate_ref * h_crit / 10))))
    dt = 0.5 / rate_ref / n_sub  # decay to exp(-0.5) in steps of ~h_crit/10
    res = dshaft.run(scene, duration=n_sub * dt, sample_every=n_sub * dt, dt=dt,
                     dtype=dtype)
    # The projection in the run's precision (the initial field as the run saw it).
    t1 = np.asarray(res.final.state.temperature)
    t0 = np.asarray(scene.state.temperature, t1.dtype)
    amplitude = float((t1 * t0).sum() / (t0 * t0).sum())
    return -math.log(amplitude) / (n_sub * dt), rate_ref


def isotropy_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Decay rates along [100], [110] and [111] against ``alpha |k|^2``."""
    cells = 12 if fast else 24
    cases = []
    for name, direction in (("100", (1, 0, 0)), ("110", (1, 1, 0)), ("111", (1, 1, 1))):
        rate, ref = isotropy_rate(direction, cells, dtype=dtype)
        cases.append(make_case(f"thermal_fcc_isotropy_{name}", rate, ref, "1/s",
                               0.02 if cells >= 24 else 0.05,
                               note=f"{cells}^3 cells; lattice dispersion O((k d)^2)"))
    return cases


def energy_balance_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Heat balance of the default shaft over 7 days (and the shaft's figures)."""
    spacing = 0.2 if fast else 0.1
    scene = dshaft.scenes.drilled_shaft(spacing=spacing)
    probes = [(0.0, 0.0, -5.0), (0.6 - 0.075, 0.0, -5.0), (0.6, 0.0, -5.0)]
    res = dshaft.run(scene, duration=7 * 86400.0, sample_every=HOUR, probes=probes,
                     dtype=dtype)
    stored = np.asarray(res.energy["stored"])
    err = np.abs(np.asarray(res.energy["balance_error"]))
    value = float(err.max() / np.abs(stored).max())
    # Round-off level of the working precision (the bar is float64).
    tol = 1e-12 if is_double(dtype) else 1e-5
    note = (f"default shaft, {scene.config.grid.spacing} m spacing, 7 days, "
            "heat terms in J")
    cases = [make_case("thermal_energy_balance", value, 0.0, "1", tol,
                       rel_error=value, note=note)]
    if plots:
        _shaft_plots(plots, scene, res, dtype)
    return cases


def _shaft_plots(plots: Path, scene, res, dtype):
    """Probe temperatures, the section at the peak (a second run to that time) and
    the centre-surface difference against the 20 C limit."""
    t = np.asarray(res.times) / HOUR
    temp = np.asarray(res.probes["temperature"])
    draw.xy(plots / "thermal_shaft_temperature.png", t, list(temp.T),
            ["centre", "cage (R - 75 mm)", "surface"], "time (h)", "temperature (C)")
    peak_t = res.summary["peak_time"]
    at_peak = dshaft.run(scene, duration=max(peak_t, HOUR), sample_every=HOUR,
                         dtype=dtype)
    pos = np.asarray(at_peak.final.position)
    section = pos[:, 1] < 0.5 * scene.config.grid.unit + 1e-9
    draw.shaft_section(plots / "thermal_shaft_section.png", pos[section],
                       np.asarray(at_peak.final.temperature)[section],
                       scene.config.dim("radius"), peak_t / HOUR)
    draw.xy(plots / "thermal_shaft_difference.png", t, [temp[:, 0] - temp[:, 2]],
            ["centre - surface at z = -5 m"], "time (h)", "difference (C)", hline=20.0)


# --- cylinders: curved convective surfaces (cut cells, issue 12) ------------------

# A slice of a long cylinder (two lattice layers between insulated symmetry planes:
# the 2-D radial problem), Biot number 5 (h = 20 W/(m^2 K)), where the staircase
# is off by 3 % at 10 nodes per radius.
CYLINDER = {"radius": 0.5, "conductivity": 2.0, "density": 2400.0,
            "specific_heat": 1000.0}
CYLINDER_BIOT = 5.0
CYLINDER_HEAT = 1000.0  # W/m^3, the generation case
CYLINDER_SAMPLE_FO = 0.1  # the runs record every 0.1 in Fourier number
CYLINDER_FOURIER = (0.2, 0.5, 1.0)  # the cases (multiples of the sampling)
CYLINDER_LEVELS = (5, 10, 15, 20)  # nodes per radius R/d of the convergence table
# Explicit Euler's O(dt) error (about -0.5 % at Fo = 1 at the full limit, the
# boundary cells setting the limit) kept below the spatial one under study.
CYLINDER_DT_FRACTION = 0.1


def cylinder_centre(per_radius: float, surface: str = "cut", *,
                    dtype) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per problem, (Fourier numbers, lattice, exact) centre rise ``theta = T -
    T_inf`` of the ``CYLINDER`` slice every ``CYLINDER_SAMPLE_FO`` from Fo = 0 to 1.

    Problems: "convection", from ``theta_i`` = 1 K, cooling at Bi =
    ``CYLINDER_BIOT`` (``reference.cylinder_cooling``); "generation", from the
    ambient, ``CYLINDER_HEAT`` W/m^3 from t = 0 (``reference.cylinder_generation``);
    one scene (one compiled step) for both. Spacing ``d = R / per_radius``;
    ``surface``: "cut" or "staircase"; the time step ``CYLINDER_DT_FRACTION`` of the
    stability limit.
    """
    radius, k = CYLINDER["radius"], CYLINDER["conductivity"]
    rho_c = CYLINDER["density"] * CYLINDER["specific_heat"]
    h = CYLINDER_BIOT * k / radius
    d = radius / per_radius
    scene = dshaft.scenes.thermal_cylinder(
        length=d / math.sqrt(2), spacing=d, h_conv=h, surface=surface,
        ambient_temperature=0.0, initial_temperature=1.0, **CYLINDER)
    every = CYLINDER_SAMPLE_FO * radius**2 * rho_c / k
    count = round(1.0 / CYLINDER_SAMPLE_FO)
    fourier = np.arange(count + 1) * CYLINDER_SAMPLE_FO
    out = {}
    for problem in ("convection", "generation"):
        cooling = problem == "convection"
        if not cooling:
            scene = dataclasses.replace(
                scene.with_params(heat_rate=CYLINDER_HEAT),
                state=initial_state(scene.config.grid.shape, 0.0))
        limit = critical_dt(scene.config, scene.params, dtype)
        dt = every / math.ceil(every / (CYLINDER_DT_FRACTION * limit))
        res = dshaft.run(scene, duration=count * every, sample_every=every, dt=dt,
                         probes=[(0.0, 0.0, 0.0)], dtype=dtype)
        exact = [reference.cylinder_cooling(0.0, fo, CYLINDER_BIOT) if cooling else
                 reference.cylinder_generation(0.0, fo / CYLINDER_SAMPLE_FO * every,
                                               radius, k, rho_c, CYLINDER_HEAT, h)
                 for fo in fourier[1:]]
        out[problem] = (fourier, np.asarray(res.probes["temperature"], float)[:, 0],
                        np.concatenate([[1.0 if cooling else 0.0], exact]))
    return out


def _at(fourier, values, targets=CYLINDER_FOURIER):
    return np.asarray([values[int(np.argmin(np.abs(fourier - f)))] for f in targets])


def cylinder_errors(per_radius: float, surface: str = "cut", *,
                    dtype) -> dict[str, np.ndarray]:
    """Per problem, ``theta_lattice / theta_exact - 1`` at the centre at
    ``CYLINDER_FOURIER`` (``cylinder_centre``)."""
    return {problem: _at(fourier, lattice) / _at(fourier, exact) - 1.0
            for problem, (fourier, lattice, exact)
            in cylinder_centre(per_radius, surface, dtype=dtype).items()}


def cylinder_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Cooling by convection and uniform generation in a long cylinder: the centre
    against the exact series at 10 nodes per radius with cut cells; the full run
    adds the mesh-convergence table (``CYLINDER_LEVELS``, cut cells and staircase)
    and the staircase's error in the notes."""
    cases = []
    table = {"convection": [], "generation": []}
    for level in (10,) if fast else CYLINDER_LEVELS:
        cut = cylinder_centre(level, dtype=dtype)
        stair = None if fast else cylinder_centre(level, "staircase", dtype=dtype)
        for problem, (fourier, lattice, exact) in cut.items():
            err = _at(fourier, lattice) / _at(fourier, exact) - 1.0
            stair_err = (None if stair is None else
                         _at(fourier, stair[problem][1]) / _at(fourier, exact) - 1.0)
            table[problem].append((level, err, stair_err))
            if level == 10:
                cases += _cylinder_level_cases(problem, fourier, lattice, exact,
                                               stair_err)
            if level == 10 and plots:
                curves = [lattice, exact] + ([] if stair is None else
                                             [stair[problem][1]])
                draw.xy(plots / f"thermal_cylinder_{problem}.png", fourier, curves,
                        ["cut cells", "exact", "staircase"][:len(curves)],
                        "Fourier number alpha t / R^2",
                        f"centre theta ({'1' if problem == 'convection' else 'K'}), "
                        "R/d = 10")
    if not fast:
        for problem, rows in table.items():
            for level, err, stair_err in rows:
                worst, stair_worst = np.abs(err).max(), np.abs(stair_err).max()
                cases.append(make_case(
                    f"thermal_cylinder_{problem}_r{level:02d}", worst, 0.0, "1",
                    5e-3 if level >= 10 else 1.5e-2, rel_error=worst,
                    note=f"max |error| at Fo {CYLINDER_FOURIER}, R/d = {level}: cut "
                         f"cells {100 * worst:.3f} %, staircase "
                         f"{100 * stair_worst:.3f} %"))
            if plots:
                draw.xy(plots / f"thermal_cylinder_{problem}_convergence.png",
                        np.asarray([r[0] for r in rows], float),
                        [100 * np.asarray([np.abs(r[1]).max() for r in rows]),
                         100 * np.asarray([np.abs(r[2]).max() for r in rows])],
                        ["cut cells", "staircase"], "nodes per radius R/d",
                        "max centre error (%)")
    return cases


def _cylinder_level_cases(problem, fourier, lattice, exact, stair_err) -> list[Case]:
    """The cases at 10 nodes per radius: the centre at each ``CYLINDER_FOURIER``."""
    unit = "1" if problem == "convection" else "K"
    cases = []
    for i, (fo, value, ref) in enumerate(zip(CYLINDER_FOURIER, _at(fourier, lattice),
                                             _at(fourier, exact))):
        stair = ("" if stair_err is None else
                 f"; staircase {100 * stair_err[i]:+.2f} %")
        cases.append(make_case(
            f"thermal_cylinder_{problem}_fo{round(10 * fo):02d}", value, ref, unit,
            5e-3, note=f"Bi = {CYLINDER_BIOT:g}, centre at Fo = {fo:g}, R/d = 10 "
                       f"(R/u = {10 * math.sqrt(2):.1f}), cut cells{stair}; error "
                       f"relative to theta = T - T_inf there; dt = "
                       f"{CYLINDER_DT_FRACTION:g} x limit"))
    return cases


PRODUCERS = [
    Producer(("thermal_adiabatic_final", "thermal_adiabatic_transient",
              "thermal_adiabatic_transient_temperature"), adiabatic_cases),
    Producer(("thermal_slab_generation_24h", "thermal_slab_generation_168h",
              "thermal_slab_generation_quarter_24h"), slab_cases),
    Producer(("thermal_semi_infinite",), semi_infinite_cases),
    Producer(("thermal_fcc_isotropy_100", "thermal_fcc_isotropy_110",
              "thermal_fcc_isotropy_111"), isotropy_cases),
    Producer(("thermal_energy_balance",), energy_balance_cases),
    Producer(tuple(f"thermal_cylinder_{problem}_{tag}"
                   for problem in ("convection", "generation")
                   for tag in [f"fo{round(10 * f):02d}" for f in CYLINDER_FOURIER]
                   + [f"r{n:02d}" for n in CYLINDER_LEVELS]), cylinder_cases),
]
