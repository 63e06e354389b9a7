"""Calibration benchmarks for ``dshaft bench``: ``calibration_benchmarks(quick)``,
registered through the ``dshaft.bench`` entry point as ``SECTIONS`` (a sub-table of
the throughput section, key ``"1.calibration"``).

- Batch throughput: a table of concretes and soils calibrated in one compiled,
  vmapped call (``fit_wave_speeds_batch``), targets per second and simulations
  (forward + reverse) per second, after compilation.
- The seed's trial-and-error search against the gradient fit: forward simulations
  that bisection and secant search on ``log kn`` need to bring a central-spring
  lattice's P speed along [100] within ``tol`` of the target, with the same
  specimen and estimator, against ``fit_wave_speeds``'s count. Bisection starts
  from the bracket [kn0/4, 4 kn0] and secant from (kn0, 1.5 kn0), kn0 = m (c/d)^2
  being the same dimensional start as the gradient fit. Each gradient iteration is
  one forward simulation plus its reverse pass (about 2-3 forward costs with
  checkpointing), so seconds are reported too.
"""

from __future__ import annotations

import math
import time

from calibration import wave_speed as ws
from calibration.batch import fit_wave_speeds_batch
from calibration.fit import fit_wave_speeds, node_mass
from calibration.targets import targets_from_material
from dshaft._util import working_dtype
from dshaft.bench.registry import Section

# (name, E Pa, nu, rho kg/m^3): concretes and soils.
MATERIALS = [
    ("C20/25", 30e9, 0.2, 2350.0), ("C30/37", 33e9, 0.2, 2400.0),
    ("C40/50", 35e9, 0.2, 2450.0), ("C50/60", 37e9, 0.2, 2500.0),
    ("dense sand", 80e6, 0.3, 2000.0), ("loose sand", 20e6, 0.3, 1800.0),
    ("stiff clay", 50e6, 0.35, 1950.0), ("gravel", 150e6, 0.3, 2100.0),
]


def _forward_speed(spec, mass, kn, c_nom, dtype, ks=0.0) -> float:
    """One forward measurement (m/s), no gradient."""
    params = ws.specimen_params({"mass": mass, "kn": kn, "ks": ks}, dtype)
    c, _, _ = ws.run_speed(spec, params, c_nom, dtype)
    return float(c)


def search_counts(target: float = 4000.0, spacing: float = 0.05,
                  density: float = 2400.0, tol: float = 1e-4,
                  width: float = ws.DEFAULT_WIDTH, max_sims: int = 60,
                  dtype=None) -> dict:
    """Forward simulations for bisection, secant and the gradient fit (see doc)."""
    dtype = working_dtype(dtype)
    mass = node_mass(density, spacing)
    spec = ws.build_specimen(spacing, "100", "bulk", "p", False, False, width)
    kn0 = mass * (target / spacing) ** 2

    def err(log_kn):
        c = _forward_speed(spec, mass, math.exp(log_kn), target, dtype)
        return math.log(c / target)

    start = time.perf_counter()
    lo, hi = math.log(kn0 / 4.0), math.log(4.0 * kn0)
    f_lo, n_bis = err(lo), 1
    while n_bis < max_sims:
        mid = 0.5 * (lo + hi)
        f_mid = err(mid)
        n_bis += 1
        if abs(math.expm1(f_mid)) <= tol:
            break
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    t_bis = time.perf_counter() - start
    start = time.perf_counter()
    x0, x1 = math.log(kn0), math.log(1.5 * kn0)
    f0, f1, n_sec = err(x0), err(x1), 2
    while abs(math.expm1(f1)) > tol and n_sec < max_sims:
        x0, x1, f0 = x1, x1 - f1 * (x1 - x0) / (f1 - f0), f1
        f1 = err(x1)
        n_sec += 1
    t_sec = time.perf_counter() - start
    fit = fit_wave_speeds(target, None, spacing=spacing, density=density,
                          orientation="100", tol=tol, width=width, dtype=dtype)
    return {"bisection": n_bis, "secant": n_sec, "gradient": fit.simulations,
            "seconds_bisection": t_bis, "seconds_secant": t_sec,
            "seconds_gradient": fit.seconds}


def _secant(fn, x0, tol, max_sims):
    """1-D secant on log stiffness from (x0, x0 + 0.2): (x, f(x), simulations)."""
    x1 = x0 + 0.2
    f0, f1, n = fn(x0), fn(x1), 2
    while abs(math.expm1(f1)) > tol and n < max_sims:
        x0, x1, f0 = x1, x1 - f1 * (x1 - x0) / (f1 - f0), f1
        f1 = fn(x1)
        n += 1
    return x1, f1, n


def search_counts_2d(youngs: float = 30e9, poisson: float = 0.2,
                     density: float = 2400.0, spacing: float = 0.05,
                     orientation: str = "111", tol: float = 1e-3,
                     width: float = ws.DEFAULT_WIDTH, max_sims: int = 200,
                     dtype=None) -> dict:
    """(kn, ks) by the seed's alternating one-at-a-time search (secant on kn for
    c_p, then on ks for c_s, repeat until both hold), against the gradient fit;
    [111] without rotations, forward simulations counted."""
    dtype = working_dtype(dtype)
    t = targets_from_material(youngs, poisson, density)
    mass = node_mass(density, spacing)
    spec_p = ws.build_specimen(spacing, orientation, "bulk", "p", True, False, width)
    spec_s = ws.build_specimen(spacing, orientation, "bulk", "s", True, False, width)
    u, w = math.log(mass * (t.cp / spacing) ** 2), math.log(mass * (t.cs / spacing) ** 2)

    def err_p(u_, w_):
        c = _forward_speed(spec_p, mass, math.exp(u_), t.cp, dtype, math.exp(w_))
        return math.log(c / t.cp)

    def err_s(u_, w_):
        c = _forward_speed(spec_s, mass, math.exp(u_), t.cs, dtype, math.exp(w_))
        return math.log(c / t.cs)

    start, sims = time.perf_counter(), 0
    while sims < max_sims:
        u, _, n = _secant(lambda x, w=w: err_p(x, w), u, tol, max_sims)
        sims += n
        w, _, n = _secant(lambda y, u=u: err_s(u, y), w, tol, max_sims)
        sims += n
        sims += 1
        if abs(math.expm1(err_p(u, w))) <= tol:
            break
    seconds = time.perf_counter() - start
    fit = fit_wave_speeds(t.cp, t.cs, spacing=spacing, density=density,
                          orientation=orientation, rotations=False, tol=tol, width=width,
                          dtype=dtype)
    return {"alternating_secant": sims, "gradient": fit.simulations,
            "seconds_alternating_secant": seconds, "seconds_gradient": fit.seconds}


def calibration_benchmarks(quick: bool, dtype=None) -> list[dict]:
    """Rows {name, value, unit, method} for ``dshaft bench``."""
    dtype = working_dtype(dtype)
    rows = []
    width = 12.0 if quick else ws.DEFAULT_WIDTH
    mats = MATERIALS[:2] + MATERIALS[4:5] if quick else MATERIALS
    t = [targets_from_material(e, nu, rho) for _, e, nu, rho in mats]
    batch = fit_wave_speeds_batch([x.cp for x in t], [x.cs for x in t],
                                  [x.density for x in t], orientation="111",
                                  rotations=False, iterations=5 if quick else 6,
                                  width=width, dtype=dtype)
    done = [f for f in batch.fits if f.converged]
    worst = max((max(f.rel_error_cp, f.rel_error_cs) for f in done), default=math.nan)
    left = [f"{name} (c_s/c_p = {f.target_cs / f.target_cp:.3f}: {f.reason})"
            for (name, *_), f in zip(mats, batch.fits) if not f.converged]
    method = (f"fit_wave_speeds_batch: {len(t)} materials, [111] without rotations, "
              f"W = {width:g} d, one jit(vmap) call, compiled run timed; "
              f"{len(done)} converged, worst relative speed error {worst:.2e}"
              + (f"; not converged: {'; '.join(left)}" if left else ""))
    rows.append({"name": "calibration_batch_throughput", "value": batch.throughput,
                 "unit": "targets/s", "method": method})
    rows.append({"name": "calibration_batch_simulations", "value":
                 batch.simulations_per_second, "unit": "simulations/s",
                 "method": method + " (forward + reverse per simulation)"})
    counts = search_counts(tol=1e-4, width=width, dtype=dtype)
    for name in ("bisection", "secant", "gradient"):
        rows.append({"name": f"calibration_simulations_{name}", "value": counts[name],
                     "unit": "simulations",
                     "method": f"forward simulations to |c_p/target - 1| <= 1e-4, [100] "
                               f"central springs, W = {width:g} d; "
                               f"{counts['seconds_' + name]:.1f} s"})
    if quick:  # the 2-D search is one more set of compiles: full run only
        rows.append({"name": "calibration_simulations_2d", "value": None,
                     "unit": "simulations",
                     "method": "not run in --quick (the full run measures it)"})
        return rows
    counts2 = search_counts_2d(tol=1e-3, width=width, dtype=dtype)
    for name in ("alternating_secant", "gradient"):
        rows.append({"name": f"calibration_simulations_2d_{name}",
                     "value": counts2[name], "unit": "simulations",
                     "method": f"forward simulations to c_p and c_s within 1e-3, (kn, ks) "
                               f"along [111] without rotations, W = {width:g} d; "
                               f"{counts2['seconds_' + name]:.1f} s"})
    return rows


# A sub-table of the throughput section (``dshaft.bench.registry``).
SECTIONS = [Section(key="1.calibration", title="Calibration: simulations per fit",
                    run=calibration_benchmarks)]
