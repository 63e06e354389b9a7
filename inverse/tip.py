"""Thermal integrity profiling (ASTM D7949): thermal-wire records to the shaft's
radius profile, anomalies, cage offset and cover, with credible intervals.

``invert(records, shaft=ShaftPrior(length, diameter), cage=Cage(diameter), ...)``
fits the curing model of ``inverse.tip_model`` (the shaft's radius per wire
sector and depth, the cage offset, the mix's heat, tau and beta, the placement and
soil temperatures, the soil conductivity, and the time when the record has none)
to the wire temperatures:

- MAP by Levenberg-Marquardt on the exact Jacobian (forward mode, coloured),
  with the radius's differences along depth and round the circumference
  regularised edge-preservingly (``regulariser="edge"``, the default: a Cauchy
  prior ``log(1 + (d / s)^2)`` on each difference ``d`` with the scales ``s`` =
  ``TV_SCALE``, ``ANGLE_TV_SCALE``), by total variation (``"tv"``, ``|d| / s``)
  or by squared differences (``"smooth"``), all iteratively reweighted, and
  the optional poured volume as one more observation (``POUR_SD`` of it). The
  Cauchy prior charges a real step of 25 % in radius ~7 nats where TV charges
  ~30: TV's price made the fit shrink a one-sided inclusion and move the soil's
  conductivity and temperature instead (catalogue shaft T02: radius rms 12 mm
  with TV, 5 mm with the Cauchy prior).
- A two-grid correction of the lattice's discretisation error: one Gauss-Newton
  step on the residual of a run at ``FINE_RATIO`` times the spacing (the coarse
  Jacobian); the step's size also stands for the error that is left.
- The posterior by Laplace's approximation (the Gauss-Newton Hessian, the
  regulariser's reweighted curvature, the noise scaled up by the misfit when
  the model does not fit to the noise, plus the correction's outer product),
  sampled for every reported interval.
- Anomalies: depths where the cross-section's area, or one sector's, differs from
  the shaft's own median by at least ``MIN_CHANGE`` with a 90 % interval that
  excludes no change; adjacent depths merge into one anomaly. The verdict is
  "anomaly" when there is one, "intact" when the 90 % band rules out area
  changes of ``RULE_OUT`` everywhere, and "inconclusive" otherwise.
- Practice's linear rule (``linear_rule``) beside it, from the same records.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import numpy as np

from dshaft.errors import InputError
from dshaft.thermal import Mix, Soil
from inverse.prior import ShaftPrior
from inverse.report import TipReport
from inverse.tip_linear import linear_rule
from inverse.tip_model import HOUR, RADIUS_SD, TipModel, Wires, bounded_log_radius
from inverse.tip_records import TipRecord
from inverse.tip_summary import MIN_CHANGE, RULE_OUT, summarise  # noqa: F401

# C, model error added to the reading noise in quadrature: a 0.1 m lattice
# against a 0.065 m one differs by 0.12 C rms on an intact 1.2 m shaft (at the
# default 0.15 m the two-grid correction takes out most of the difference).
MODEL_FLOOR = 0.12
POUR_SD = 0.012  # relative sd of a given poured volume (truck tickets' +-2 %)
FINE_RATIO = 2.0 / 3.0  # the correcting lattice's spacing over the inversion's
TV_SCALE = 0.01  # log-radius change per knot the TV prior allows freely
ANGLE_TV_SCALE = 0.02  # the same round the circumference
SMOOTH_SCALE = 0.02  # sd of a log-radius difference for the "smooth" regulariser
TV_EPS = 0.003  # smoothing of |x| in the TV term (log-radius)
SAMPLES = 400
# The search ends when a step gains less than this in the log posterior (a
# likelihood ratio of e^0.25: no evidence for the change).
TOLERANCE = 0.25
REGULARISERS = ("tv", "smooth", "edge")
DEFAULT_SITE = {"placement_temperature": 25.0, "air_temperature": 25.0,
                "h_conv": 10.0}


@dataclasses.dataclass(frozen=True)
class Cage:
    """The reinforcing cage: ``diameter`` (m; the wires sit on it) and the wires'
    angles (degrees, one per wire; None: evenly spaced from 0)."""

    diameter: float
    angles: tuple | None = None

    def wire_angles(self, n_wires: int) -> np.ndarray:
        if self.angles is None:
            return 360.0 * np.arange(n_wires) / n_wires
        a = np.asarray(self.angles, float)
        if len(a) != n_wires:
            raise InputError(f"cage.angles has {len(a)} angles but the record has "
                             f"{n_wires} wires; give one angle per wire")
        return a


def default_spacing(diameter: float) -> float:
    """The inversion's lattice spacing, m: 0.15 m, or D/8 for slimmer shafts
    (at least four lattice spacings across the radius). On a 1.2 m x 10 m shaft
    a 10 % neck read at 24 h comes out at -10.2 % [-10.8, -9.5] at 0.15 m and
    -10.4 % [-11.0, -9.7] at 0.12 m (records at 0.065 m), in a quarter of the
    time."""
    return min(0.15, diameter / 8.0)


def _merge(records) -> TipRecord:
    """One record from several of the same shaft (same depths and wires)."""
    records = [records] if isinstance(records, TipRecord) else list(records)
    if not records:
        raise InputError("invert needs at least one TipRecord")
    first = records[0]
    for r in records[1:]:
        if r.wires != first.wires or not np.allclose(r.depth, first.depth):
            raise InputError(f"record {r.source!r} has other depths or wires than "
                             f"{first.source!r}; records of one shaft must share them")
        if r.times is None or first.times is None:
            raise InputError("several records need their times (a time_h column)")
    if len(records) == 1:
        return first
    times = np.concatenate([r.times for r in records])
    order = np.argsort(times)
    temp = np.concatenate([r.temperature for r in records])[order]
    noise = float(np.sqrt(np.mean([r.noise**2 for r in records])))
    return dataclasses.replace(first, times=times[order], temperature=temp,
                               noise=noise, source="; ".join(r.source for r in records))


def _check(record: TipRecord, shaft: ShaftPrior, cage: Cage):
    if not isinstance(shaft, ShaftPrior):
        raise InputError("shaft must be an inverse.ShaftPrior(length=, diameter=)")
    if not (0 < cage.diameter < shaft.diameter):
        raise InputError(f"cage diameter {cage.diameter} m must lie in (0, "
                         f"{shaft.diameter}) m, inside the shaft")
    if record.depth[-1] > shaft.length + 1e-9 or record.depth[0] < -1e-9:
        raise InputError(f"record depths span {record.depth[0]:.2f}-"
                         f"{record.depth[-1]:.2f} m, outside the shaft's 0-"
                         f"{shaft.length} m")


class _Objective:
    """The MAP objective's pieces in whitened coordinates (module docstring)."""

    def __init__(self, model: TipModel, data, sigma, regulariser, pour_volume):
        self.model = model
        self.data = np.asarray(data, float).reshape(-1)
        self.ok = np.isfinite(self.data)
        self.sigma = float(sigma)
        lay = model.layout
        k_n, s_n = len(lay.knots), lay.sectors
        # Differences of the (K, S) log-radius along depth and round the sectors.
        rows = []
        for k in range(k_n - 1):
            for s in range(s_n):
                rows.append(((k + 1) * s_n + s, k * s_n + s, 1.0 / TV_SCALE))
        if s_n > 1:
            for k in range(k_n):
                for s in range(s_n):
                    rows.append((k * s_n + (s + 1) % s_n, k * s_n + s,
                                 1.0 / ANGLE_TV_SCALE))
        d = np.zeros((len(rows), lay.size))
        for n, (a, b, w) in enumerate(rows):
            d[n, a] += w * RADIUS_SD
            d[n, b] -= w * RADIUS_SD
        self.diff = d  # scaled differences: the TV term is sum |diff z|
        self.regulariser = regulariser
        self.pour_volume = pour_volume

    def regularise(self, z):
        """(value, gradient, curvature) of the radius regulariser at ``z``."""
        x = self.diff @ z
        if self.regulariser == "smooth":
            s = TV_SCALE / SMOOTH_SCALE  # diff is scaled by 1/TV_SCALE
            return (0.5 * s**2 * x @ x, s**2 * self.diff.T @ x,
                    s**2 * self.diff.T @ self.diff)
        if self.regulariser == "edge":
            # Cauchy (Student-t, one degree of freedom) on the scaled differences:
            # log(1 + x^2), quadratic below the TV scales and nearly flat for a
            # real step; curvature the iteratively reweighted 2 / (1 + x^2).
            q = 1.0 + x**2
            w = 2.0 / q
            return (np.sum(np.log(q)), self.diff.T @ (w * x),
                    self.diff.T @ (self.diff * w[:, None]))
        eps = TV_EPS / TV_SCALE
        root = np.sqrt(x**2 + eps**2)
        return (np.sum(root - eps), self.diff.T @ (x / root),
                self.diff.T @ (self.diff / root[:, None]))

    def volume(self, z):
        """(residual, gradient) of the poured-volume observation (None without)."""
        if self.pour_volume is None:
            return None
        m = self.model
        n_r = m.layout.n_radius
        x = RADIUS_SD * np.asarray(z[:n_r], float)
        r, slope = bounded_log_radius(x, np)
        r = r.reshape(len(m.layout.knots), -1)
        dr = (RADIUS_SD * slope).reshape(r.shape)
        gaps = np.diff(m.layout.knots)  # trapezoid weights of the knots
        h = np.concatenate([gaps, [0.0]]) / 2 + np.concatenate([[0.0], gaps]) / 2
        base = math.pi * m.radius**2 * h[:, None] / r.shape[1]
        vol = float(np.sum(base * np.exp(2 * r)))
        scale = POUR_SD * self.pour_volume
        res = (vol - self.pour_volume) / scale
        grad = np.zeros(m.layout.size)
        grad[:n_r] = (base * 2 * np.exp(2 * r) * dr).reshape(-1) / scale
        return res, grad

    def total(self, z, f_data, g_data):
        """(value, gradient, curvature without the data's) of the objective from
        the data misfit's value and gradient at ``z``."""
        r_val, r_grad, r_hess = self.regularise(z)
        f = f_data + 0.5 * z @ z + r_val
        g = g_data + z + r_grad
        h = np.eye(len(z)) + r_hess
        vol = self.volume(z)
        if vol is not None:
            f += 0.5 * vol[0] ** 2
            g = g + vol[0] * vol[1]
            h = h + np.outer(vol[1], vol[1])
        return float(f), g, h

    def system(self, z, prediction, jac):
        """(gradient, Gauss-Newton Hessian) at ``z`` with the Jacobian ``jac``."""
        e = (np.asarray(prediction).reshape(-1) - self.data)[self.ok] / self.sigma
        j = jac[self.ok] / self.sigma
        _, g, h = self.total(z, 0.5 * e @ e, j.T @ e)
        return g, h + j.T @ j

    def chi2(self, prediction) -> tuple[float, int]:
        e = (np.asarray(prediction).reshape(-1) - self.data)[self.ok] / self.sigma
        return float(e @ e), int(self.ok.sum())


def _fit(model: TipModel, objective: _Objective, iterations: int, progress):
    """The MAP from the prior mean by Levenberg-Marquardt on the exact Jacobian
    (forward mode, coloured; ``TipModel.jacobian_fn``), trial steps judged by a
    forward run. Returns (z, prediction, jacobian at z, (prediction, jacobian) at
    the prior mean, objective history)."""
    jac_fn = model.jacobian_fn()
    forward = jax.jit(lambda x: model.predict(x).reshape(-1))
    z = np.zeros(model.layout.size)
    y, jac = jac_fn(z)
    first = (y, jac)

    def value(x, pred):
        e = (np.asarray(pred) - objective.data)[objective.ok] / objective.sigma
        return objective.total(x, 0.5 * e @ e, np.zeros_like(x))[0]

    f = value(z, y)
    mu, history = 1e-2, [f]
    for it in range(iterations):
        g, h = objective.system(z, y, jac)
        accepted = False
        for _ in range(10):
            step = np.linalg.solve(h + mu * np.diag(np.diag(h)), -g)
            y_t = np.asarray(forward(z + step))
            f_t = value(z + step, y_t)
            if np.isfinite(f_t) and f_t < f:
                accepted = True
                break
            mu *= 4.0
        if progress is not None:
            progress(it + 1, iterations, f_t if accepted else f)
        if not accepted:
            break
        gain = f - f_t
        z, f = z + step, f_t
        mu = max(mu / 4.0, 1e-6)
        history.append(f)
        y, jac = jac_fn(z)
        if gain < TOLERANCE:
            break
    return z, y, jac, first, history


def invert(records, shaft: ShaftPrior, mix: Mix | None = None, soil: Soil | None = None,
           cage: Cage | None = None, site: dict | None = None,
           pour_volume: float | None = None, time_h: float | None = None,
           spacing: float | None = None, regulariser: str = "edge",
           iterations: int = 6,
           progress=None, seed: int = 0) -> TipReport:
    """Invert thermal-wire records of one shaft (module docstring).

    records: a ``TipRecord`` or several of the same shaft (other times). shaft:
    its design length and diameter. mix, soil, site: the as-designed values
    (priors); site holds ``placement_temperature``, ``air_temperature`` (C) and
    ``h_conv`` (W/(m^2 K)). cage: ``Cage(diameter, angles)``; None: 150 mm cover.
    pour_volume: m^3, poured concrete (practice's anchor). time_h: hours since
    the pour when the record has no times (the prior's mean; fitted).
    spacing: the inversion's lattice spacing, m (None: ``default_spacing``).
    iterations: at most this many Levenberg-Marquardt steps. progress: None or
    ``fn(iteration, iterations, objective)``.
    """
    t_start = time.perf_counter()
    record = _merge(records)
    mix = Mix() if mix is None else mix
    soil = Soil() if soil is None else soil
    site = {**DEFAULT_SITE, **(site or {})}
    unknown = sorted(set(site) - set(DEFAULT_SITE))
    if unknown:
        raise InputError(f"site: unknown key {unknown[0]!r} (valid: "
                         f"{', '.join(DEFAULT_SITE)})")
    cage = Cage(shaft.diameter - 0.3) if cage is None else cage
    _check(record, shaft, cage)
    if regulariser not in REGULARISERS:
        raise InputError(f"regulariser={regulariser!r} must be one of {REGULARISERS}")
    if pour_volume is not None and not pour_volume > 0:
        raise InputError(f"pour_volume={pour_volume} must be > 0 (m^3)")
    times = record.times
    if times is None:
        if time_h is None:
            raise InputError("the record has no time_h column: give time_h, the hours "
                             "since the pour when it was read (a prior, fitted)")
        if not 1.0 <= time_h <= 24 * 14:
            raise InputError(f"time_h={time_h} must lie in [1, 336] hours")
        site["time_s"] = float(time_h) * HOUR
    angles = cage.wire_angles(len(record.wires))
    wires = Wires(angles=angles, radius=cage.diameter / 2.0, depth=record.depth,
                  times=times)
    spacing = default_spacing(shaft.diameter) if spacing is None else float(spacing)
    model = TipModel(shaft.length, shaft.diameter, wires, mix, soil, site, spacing)
    sigma = math.hypot(record.noise, MODEL_FLOOR)
    objective = _Objective(model, record.temperature, sigma, regulariser, pour_volume)
    z, y, jac, first, history = _fit(model, objective, iterations, progress)
    # Discretisation error: one Gauss-Newton step on a finer lattice's residual
    # (its forward run at the MAP, the coarse Jacobian), a two-grid correction;
    # the correction also measures the error left, and widens the intervals.
    fine = TipModel(shaft.length, shaft.diameter, wires, mix, soil, site,
                    spacing * FINE_RATIO)
    y_fine = np.asarray(jax.jit(fine.predict)(z)).reshape(-1)
    g_fine, hess = objective.system(z, y_fine, jac)
    dz = -np.linalg.solve(hess, g_fine)
    z, y = z + dz, y_fine + jac @ dz
    chi2, n_data = objective.chi2(y)
    scale = max(1.0, chi2 / max(n_data, 1))
    cov = np.linalg.inv(hess) * scale + np.outer(dz, dz)
    cov = 0.5 * (cov + cov.T)
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(z, cov, size=SAMPLES, method="cholesky")
    # Practice's rule from the design-value prediction and its Jacobian.
    lin = linear_rule(record, model, first[0], first[1], pour_volume)
    return summarise(model, record, z, draws, y, lin, chi2, n_data, scale, history,
                     time.perf_counter() - t_start)
