"""The impedance-profile mode: impedance against depth on a grid of cells, with
total-variation or smoothness regularisation, as PIT-W's profile analysis does by
hand, but fitted and with a credible band.

``impedance_profile(record, shaft)``: the intact fit of ``inverse.fitting`` starts
the wave speed, length, soil, toe and pulse (all refined with the profile); the
shaft from ``problem.MIN_TOP`` to the intact fit's toe is cut into cells (about two rod segments, at least
``MIN_CELL``), each with its own impedance ratio ``r_j`` (the rod's defect bands
laid end to end). Levenberg-Marquardt minimises

    0.5 sum_b |r_b|^2 / (v_b tau_b) + weight * sum_j phi(log r_j+1 - log r_j)

with the data term weighted by ``inverse.laplace``'s noise model, one block per
record and sensor (taken from the intact fit's residual), ``phi(x) = sqrt(x^2 + eps^2)`` for
``"tv"`` (sharp steps survive: a neck is a box) or ``x^2 / 2`` for ``"smooth"``,
and the first cell tied to the nominal section by the same term. The band is the
Gauss-Newton Laplace posterior's 5-95 % at each depth (marginal over the other
unknowns), conditional on ``weight`` (a choice, not inferred).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.errors import InputError
from inverse import laplace as lp
from inverse import problem
from inverse.fitting import Fit

REGULARISERS = ("tv", "smooth")
MIN_CELL = 0.25  # m
EPS = 0.01
STEPS = 25
DRAWS = 2000


def impedance_profile(records, shaft, regulariser: str = "tv", weight: float = 2.0,
                      cell: float | None = None, seed: int = 0) -> dict:
    """The impedance profile of one shaft (see the module docstring): a dict of
    ``depth`` (m), ``value``, ``low``, ``high`` (impedance over nominal, 90 %
    band), ``cells`` (their tops, m), ``regulariser``, ``weight`` and
    ``misfit``."""
    checks.choice("regulariser", regulariser, REGULARISERS)
    checks.scalars(weight=weight)
    checks.positive("weight", weight)
    records = list(records) if isinstance(records, (list, tuple)) else [records]
    base = Fit(records, shaft, 0, 6, 40, toe_guard=False)
    base.run()
    theta0 = base.thetas[0]
    shaft0, _ = base.layout.unpack(jnp.asarray(theta0))
    length = float(shaft0["length"])
    dz = float(shaft0["wave_speed"]) * base.grid.dtau
    cell = max(2.0 * dz, MIN_CELL) if cell is None else float(cell)
    checks.positive("cell", cell, "m")
    tops = np.arange(problem.MIN_TOP, length - 0.5 * cell, cell)
    if tops.size < 2:
        raise InputError(f"cell={cell} m leaves fewer than 2 cells over the shaft "
                         f"({length:.2f} m): use a smaller cell")
    fit = Fit(records, shaft, tops.size, 6, 1, toe_guard=False)
    theta = _cells(fit, theta0, base.layout, tops, cell, length)
    ratio = np.array([fit.layout.defect_index(j).start + 2 for j in range(tops.size)])
    mask = jnp.ones(tops.size)
    r0 = np.asarray(fit.residual(jnp.asarray(theta), mask, 0.0))
    noise = lp.NoiseModel.from_residual(r0, fit.segments(blocks=False))
    scale = jnp.asarray(np.sqrt(noise.weights(r0)))
    total = _total(fit, mask, ratio, scale, regulariser, weight)
    free = np.r_[np.arange(fit.layout.n_shared), ratio]
    theta = _levenberg_marquardt(total, jnp.asarray(theta), free)
    jac = np.asarray(jax.jacfwd(total)(jnp.asarray(theta)))[:, free]
    h = jac.T @ jac + np.eye(free.size) / problem.PRIOR_SD**2
    cov = np.linalg.inv(h)[-ratio.size:, -ratio.size:]
    draws = np.random.default_rng(seed).multivariate_normal(
        theta[ratio], 0.5 * (cov + cov.T), DRAWS)
    bound = fit.layout.area_ratio
    depth = np.linspace(0.0, shaft.length_range[1], 400)
    value = _profile(depth, tops, cell, np.asarray(bound.value(jnp.asarray(theta[ratio]))),
                     length, float(shaft0["toe_ratio"]))
    rows = np.asarray(bound.value(jnp.asarray(draws)))
    band = np.stack([_profile(depth, tops, cell, row, length,
                              float(shaft0["toe_ratio"])) for row in rows[:400]])
    lo, hi = np.percentile(band, [5.0, 95.0], axis=0)
    r = np.asarray(fit.residual(jnp.asarray(theta), mask, 0.0))
    misfit = math.sqrt(float(np.sum((r * _noise_vector(fit)) ** 2)) /
                       sum(float(np.sum(d.velocity ** 2)) for d in fit.data))
    return {"depth": depth, "value": value, "low": np.minimum(lo, value),
            "high": np.maximum(hi, value), "cells": tops, "regulariser": regulariser,
            "weight": float(weight), "misfit": misfit}


def _cells(fit, theta0, layout0, tops, cell, length):
    """The profile fit's theta: the intact fit's shared and pulse numbers, one
    cell per defect slot at ratio 1."""
    theta = np.zeros(fit.layout.size)
    theta[: layout0.n_shared] = theta0[: layout0.n_shared]
    for j, top in enumerate(tops):
        theta[fit.layout.defect_index(j)] = [
            fit.layout.top_theta(top, length), fit.layout.thickness.theta(cell),
            fit.layout.area_ratio.theta(1.0)]
    return theta


def _noise_vector(fit) -> np.ndarray:
    return np.concatenate([np.repeat(d.noise, d.velocity.shape[0]) for d in fit.data])


def _total(fit, mask, ratio, scale, regulariser, weight):
    """The residual whose half square is the profile's objective."""
    bound = fit.layout.area_ratio
    idx = jnp.asarray(ratio)

    def total(theta):
        data = fit.residual(theta, mask, 0.0) * scale
        log_r = jnp.log(bound.value(theta[idx]))
        step = jnp.diff(jnp.concatenate([jnp.zeros(1), log_r]))
        if regulariser == "tv":
            reg = jnp.sqrt(2.0 * weight) * (step**2 + EPS**2) ** 0.25
        else:
            reg = jnp.sqrt(weight) * step
        return jnp.concatenate([data, reg])
    return total


def _levenberg_marquardt(total, theta, ratio):
    """``STEPS`` Levenberg-Marquardt steps on the ``ratio`` entries (the cells'
    and the intact fit's own unknowns; the cells' tops and thicknesses held)."""
    jac_fn = jax.jit(jax.jacfwd(total))
    total_fn = jax.jit(total)
    theta = np.asarray(theta)
    prior = 1.0 / problem.PRIOR_SD**2

    def cost(t):
        r = np.asarray(total_fn(jnp.asarray(t)))
        return 0.5 * r @ r + 0.5 * prior * t[ratio] @ t[ratio]

    lam, current = 1e-3, cost(theta)
    for _ in range(STEPS):
        r = np.asarray(total_fn(jnp.asarray(theta)))
        j = np.asarray(jac_fn(jnp.asarray(theta)))[:, ratio]
        h = j.T @ j + prior * np.eye(ratio.size)
        g = j.T @ r + prior * theta[ratio]
        trial = theta.copy()
        trial[ratio] += np.linalg.solve(h + lam * np.diag(1.0 + np.diag(h)), -g)
        value = cost(trial)
        if value < current:
            theta, current, lam = trial, value, lam * 0.3
        else:
            lam *= 10.0
    return theta


def _profile(depth, tops, cell, ratios, length, toe_ratio):
    """Impedance over nominal at ``depth`` for cell ratios (sharp cells)."""
    a = np.ones_like(depth)
    for top, r in zip(tops, ratios):
        a = np.where((depth >= top) & (depth < top + cell), r, a)
    return np.where(depth <= length, a, toe_ratio)
