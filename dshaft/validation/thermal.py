"""Thermal validation cases for ``dshaft validate`` (PHYSICS.md section 3).

Each reference is computed here independently of the network (closed forms,
quadrature, Fourier series); nothing is copied from a previous run.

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
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import numpy as np

import dshaft
from dshaft.thermal import hydration
from dshaft.scenes.thermal import adiabatic_block, periodic_block
from dshaft.validation.case import make_case

HOUR = 3600.0
ADIABATIC_MIX = dict(binder=400.0, H_u=460e3, alpha_u=0.75, tau=15 * HOUR, beta=0.75,
                     E=40e3, heat_capacity=2.4e6, reference_temperature=20.0,
                     k_u=1e-9)  # uniform field: k plays no part; tiny k lifts the dt limit


def adiabatic_reference(te_target=24 * HOUR, t0=20.0, rise=57.5, tau=15 * HOUR,
                        beta=0.75, energy=40e3, t_ref=20.0):
    """(t, T) when the equivalent age reaches ``te_target`` in adiabatic curing, s and
    degC, by quadrature of dt/dt_e = 1/age_rate(T(t_e))."""
    def temperature(te):
        return t0 + rise * math.exp(-((tau / te) ** beta)) if te > 0 else t0

    def dt_dte(te):
        t_k = temperature(te) + hydration.KELVIN
        return math.exp(-energy / hydration.GAS_CONSTANT
                        * (1 / (t_ref + hydration.KELVIN) - 1 / t_k))

    # Composite 16-point Gauss-Legendre over 400 panels: the integrand is smooth
    # (it starts at 1 and rises with the temperature), so this is exact to ~1e-12.
    nodes, weights = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0.0, te_target, 401)
    t = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        x = 0.5 * (b - a) * nodes + 0.5 * (a + b)
        t += 0.5 * (b - a) * sum(w * dt_dte(xi) for w, xi in zip(weights, x))
    return t, temperature(te_target)


def slab_reference(x, t, length=2.0, k=2.0, rho_c=2.4e6, q=1000.0, terms=400):
    """Slab with faces at 0 and uniform generation q from t = 0 (Fourier series)."""
    alpha = k / rho_c
    n = np.arange(1, 2 * terms, 2)
    series = (4 * q * length**2 / (k * (n * np.pi) ** 3) * np.sin(n * np.pi * x / length)
              * np.exp(-((n * np.pi / length) ** 2) * alpha * t))
    return q * x * (length - x) / (2 * k) - series.sum()


def _adiabatic(fast, plots):
    scene = adiabatic_block(hydration.Mix(**ADIABATIC_MIX), placement_temperature=20.0)
    final = dshaft.run(scene, duration=1e10, sample_every=1e8, dt=1e8)
    rise = float(np.asarray(final.probes["temperature"])[-1, 0]) - 20.0
    reference = ADIABATIC_MIX["H_u"] * 400 * 0.75 / 2.4e6
    every = 120.0 if fast else 30.0
    res = dshaft.run(scene, duration=16 * HOUR, sample_every=every, dt=every)
    times = np.asarray(res.times)
    alpha = np.asarray(res.probes["hydration"])[:, 0]
    temp = np.asarray(res.probes["temperature"])[:, 0]
    target = 0.75 * math.exp(-((15 / 24) ** 0.75))
    k = int(np.searchsorted(alpha, target))
    w = (target - alpha[k - 1]) / (alpha[k] - alpha[k - 1])
    t_cross = times[k - 1] + w * (times[k] - times[k - 1])
    t_cross_temp = temp[k - 1] + w * (temp[k] - temp[k - 1])
    t_ref, temp_ref = adiabatic_reference()
    if plots:
        _plot_xy(plots / "thermal_adiabatic.png", times / HOUR, [temp], ["lattice"],
                 "time (h)", "temperature (C)", ref=(t_ref / HOUR, temp_ref))
    return [
        make_case("thermal_adiabatic_final", rise, reference, "K", 5e-4,
                  note="300-year run (1e10 s); residual 1 - alpha/alpha_u ~ 1e-5"),
        make_case("thermal_adiabatic_transient", t_cross / HOUR, t_ref / HOUR, "h", 3e-3,
                  note=f"explicit Euler, dt = {res.dt:.0f} s (error first order in dt)"),
        make_case("thermal_adiabatic_transient_temperature", t_cross_temp, temp_ref,
                  "C", 1e-3),
    ]


def _slab(fast, plots):
    scene = dshaft.scenes.thermal_slab(spacing=0.04 if fast else 0.02)
    unit = scene.config.grid.unit
    lo = math.floor(0.5 / unit + 1e-9) * unit  # L/4 lies between two layers
    res = dshaft.run(scene, duration=168 * HOUR, sample_every=6 * HOUR,
                     probes=[(0.0, 0.0, 1.0), (0.0, 0.0, lo), (0.0, 0.0, lo + unit)])
    times = np.asarray(res.times)
    temp = np.asarray(res.probes["temperature"])
    cases = []
    for hours in (24, 168):
        k = int(np.argmin(np.abs(times - hours * HOUR)))
        cases.append(make_case(f"thermal_slab_generation_{hours}h", temp[k, 0],
                               slab_reference(1.0, hours * HOUR), "K", 1e-3))
    k24 = int(np.argmin(np.abs(times - 24 * HOUR)))
    w = (0.5 - lo) / unit
    quarter = (1 - w) * temp[k24, 1] + w * temp[k24, 2]
    cases.append(make_case("thermal_slab_generation_quarter_24h", quarter,
                           slab_reference(0.5, 24 * HOUR), "K", 1e-3))
    if plots:
        ref = [slab_reference(1.0, t) for t in times]
        _plot_xy(plots / "thermal_slab.png", times / HOUR, [temp[:, 0], ref],
                 ["lattice T(L/2)", "Fourier series"], "time (h)", "T rise (K)")
    return cases


def _semi_infinite(fast, plots):
    layers = 70 if fast else 140
    scene = dshaft.scenes.thermal_slab(thickness=1.0, spacing=math.sqrt(2) / layers,
                                       conductivity=2.0, density=2400.0,
                                       specific_heat=1000.0, heat_rate=0.0,
                                       face_temperature=10.0, initial_temperature=30.0)
    res = dshaft.run(scene, duration=6 * HOUR, sample_every=6 * HOUR,
                     probes=[(0.0, 0.0, 0.1)])
    alpha = 2.0 / 2.4e6
    ref = 10.0 + 20.0 * math.erf(0.1 / (2 * math.sqrt(alpha * 6 * HOUR)))
    return [make_case("thermal_semi_infinite", float(np.asarray(
        res.probes["temperature"])[-1, 0]), ref, "C", 2e-3)]


def isotropy_rate(direction, cells, spacing=0.05, k=2.0, rho_c=2.4e6):
    """(measured decay rate, alpha |k|^2) of sin(k.x) with k along ``direction``."""
    length = cells * math.sqrt(2) * spacing
    wave = 2 * math.pi / length * np.asarray(direction, float)
    scene = periodic_block(cells, spacing, k, rho_c,
                           temperature_fn=lambda p: np.sin(p @ wave))
    rate_ref = k / rho_c * float(wave @ wave)
    h_crit = dshaft.thermal.network.critical_dt(scene.config, scene.params)
    n_sub = max(1, int(round(0.5 / (rate_ref * h_crit / 10))))
    dt = 0.5 / rate_ref / n_sub  # decay to exp(-0.5) in steps of ~h_crit/10
    res = dshaft.run(scene, duration=n_sub * dt, sample_every=n_sub * dt, dt=dt)
    t0 = np.asarray(scene.state.temperature)
    t1 = np.asarray(res.final.state.temperature)
    amplitude = float((t1 * t0).sum() / (t0 * t0).sum())
    return -math.log(amplitude) / (n_sub * dt), rate_ref


def _isotropy(fast, plots):
    cells = 12 if fast else 24
    cases = []
    for name, direction in (("100", (1, 0, 0)), ("110", (1, 1, 0)), ("111", (1, 1, 1))):
        rate, ref = isotropy_rate(direction, cells)
        cases.append(make_case(f"thermal_fcc_isotropy_{name}", rate, ref, "1/s",
                               0.02 if cells >= 24 else 0.05,
                               note=f"{cells}^3 cells; lattice dispersion O((k d)^2)"))
    return cases


def _shaft_run(fast):
    spacing = 0.2 if fast else 0.1
    scene = dshaft.scenes.drilled_shaft(spacing=spacing)
    probes = [(0.0, 0.0, -5.0), (0.6 - 0.075, 0.0, -5.0), (0.6, 0.0, -5.0)]
    return scene, dshaft.run(scene, duration=7 * 86400.0, sample_every=HOUR,
                             probes=probes)


def _energy_and_plots(fast, plots):
    scene, res = _shaft_run(fast)
    stored = np.asarray(res.energy["stored"])
    err = np.abs(np.asarray(res.energy["balance_error"]))
    value = float(err.max() / np.abs(stored).max())
    # Round-off level of the working precision (the bar is float64).
    tol = 1e-12 if jax.config.jax_enable_x64 else 1e-5
    cases = [make_case("thermal_energy_balance", value, 0.0, "1", tol,
                       rel_error=value, note=f"default shaft, {scene.config.grid.spacing}"
                       " m spacing, 7 days, heat terms in J")]
    if plots:
        _shaft_plots(plots, scene, res)
    return cases


def _shaft_plots(plots: Path, scene, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(res.times) / HOUR
    temp = np.asarray(res.probes["temperature"])
    _plot_xy(plots / "thermal_shaft_temperature.png", t, list(temp.T),
             ["centre", "cage (R - 75 mm)", "surface"], "time (h)", "temperature (C)")
    peak_t = res.summary["peak_time"]
    at_peak = dshaft.run(scene, duration=max(peak_t, HOUR), sample_every=HOUR)
    pos = np.asarray(at_peak.final.position)
    field = np.asarray(at_peak.final.temperature)
    section = pos[:, 1] < 0.5 * scene.config.grid.unit + 1e-9
    fig, ax = plt.subplots(figsize=(4, 7))
    sc = ax.scatter(pos[section, 0], pos[section, 2], c=field[section], s=8,
                    cmap="inferno", marker="s")
    ax.axvline(scene.config.dim("radius"), color="w", lw=0.8)
    fig.colorbar(sc, label="temperature (C)")
    ax.set(xlabel="r (m)", ylabel="z (m)", title=f"section at peak, t = {peak_t/HOUR:.0f} h")
    fig.savefig(plots / "thermal_shaft_section.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    diff = temp[:, 0] - temp[:, 2]
    _plot_xy(plots / "thermal_shaft_difference.png", t, [diff],
             ["centre - surface at z = -5 m"], "time (h)", "difference (C)", hline=20.0)


def _plot_xy(path, x, ys, labels, xlabel, ylabel, ref=None, hline=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for y, label in zip(ys, labels):
        ax.plot(x, y, label=label)
    if ref is not None:
        ax.plot(*ref, "kx", label="reference")
    if hline is not None:
        ax.axhline(hline, color="r", ls="--", label=f"{hline:g} C limit")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.legend()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def _named(fn, names):
    fn.case_names = names
    return fn


PRODUCERS = [
    _named(_adiabatic, ["thermal_adiabatic_final", "thermal_adiabatic_transient",
                        "thermal_adiabatic_transient_temperature"]),
    _named(_slab, ["thermal_slab_generation_24h", "thermal_slab_generation_168h",
                   "thermal_slab_generation_quarter_24h"]),
    _named(_semi_infinite, ["thermal_semi_infinite"]),
    _named(_isotropy, ["thermal_fcc_isotropy_100", "thermal_fcc_isotropy_110",
                       "thermal_fcc_isotropy_111"]),
    _named(_energy_and_plots, ["thermal_energy_balance"]),
]
