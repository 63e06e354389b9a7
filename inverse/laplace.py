"""The Gauss-Newton/Laplace posterior at an optimum, and its evidence.

Residuals of a real record are neither white nor stationary: the noise is
coloured, and what the model cannot reproduce (its coarse grid, the pulse's
exact shape, the toe's spring, the soil's layering) leaves structured misfit,
largest under the first arrival. Each sensor's residual ``r`` (over its noise)
is cut into blocks of a few pulse widths (``fitting.BLOCK``); a block's ``n``
samples are taken as ``n / tau`` independent samples of variance ``v =
mean(r^2)``, with ``tau`` the integrated autocorrelation time of ``r`` there (in
samples; Sokal's window: the smallest M with M >= 5 tau(M)). Blocks keep the
first arrival's model error from drowning a later echo that stands well above
the noise of its own block. A block's ``v`` is never taken below
``(MODEL_ERROR x the record's RMS there)^2``: the rod reproduces a finer model's
record to a few per cent of its local amplitude at best (``inverse.fitting``),
and a residual of that size is model error, not an echo to be explained by a
defect. With each block's ``v`` profiled out (above its floor), the
log-likelihood is

    log L = sum_b -(n_b / (2 tau_b)) (log(2 pi v_b) + mean(r_b^2) / v_b),

its Gauss-Newton Hessian ``sum_s J_s^T J_s / (v_s tau_s)``, and with the normal
prior of ``inverse.problem`` the Laplace evidence

    log Z = log L + log p(theta*) + (k/2) log 2 pi - (1/2) log det H

over the k active unknowns. Laplace rather than BIC: BIC charges every unknown
the same ``(1/2) log n``, whatever its prior range and however well the data pin
it (the length and the wave speed are pinned only as ``2 L / c``); the Laplace
estimate's Occam factor is the ratio of posterior to prior volume, which is what
decides whether a defect pays its way.

``tau`` and ``v`` are taken from one reference residual (the fit of the highest
order) for every order, so that all orders are judged on the same noise model.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from inverse.problem import PRIOR_SD


def correlation_time(r: np.ndarray) -> float:
    """Integrated autocorrelation time of ``r`` in samples (>= 1)."""
    r = np.asarray(r, float) - np.mean(r)
    n = r.size
    spectrum = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    if acf[0] <= 0:
        return 1.0
    rho = acf / acf[0]
    tau = 1.0
    for m in range(1, n):
        tau = 1.0 + 2.0 * np.sum(rho[1: m + 1])
        if m >= 5.0 * tau:
            break
    return float(max(tau, 1.0))


@dataclasses.dataclass(frozen=True)
class NoiseModel:
    """Per residual block (of a record x sensor): sample slices and correlation
    time ``tau`` (at most a quarter of the block); the variance ``v`` is each
    fit's own."""

    slices: tuple
    tau: np.ndarray
    floor: np.ndarray  # per block, the least variance: the model error's

    @classmethod
    def from_residual(cls, r: np.ndarray, slices: tuple, signal=None,
                      model_error: float = 0.0) -> NoiseModel:
        """Correlation times from the residual ``r``; with the record's own
        ``signal`` (over its noise, like ``r``), each block's variance is at least
        ``(model_error x its signal's RMS)^2``."""
        tau = np.array([min(correlation_time(r[s]), r[s].size / 4.0) for s in slices])
        floor = np.zeros(len(slices)) if signal is None else np.array(
            [model_error**2 * np.mean(signal[s] ** 2) for s in slices])
        return cls(slices, tau, floor)

    def _variance(self, r, k, s) -> tuple[float, float]:
        """(v, the block's mean square residual)."""
        mean = max(float(np.mean(r[s] ** 2)), 1e-300)
        return max(mean, float(self.floor[k])), mean

    def weights(self, r: np.ndarray) -> np.ndarray:
        """(n,) per-sample weight 1/(v tau) of each block, ``v`` from ``r``."""
        w = np.empty(r.size)
        for k, (s, tau) in enumerate(zip(self.slices, self.tau)):
            w[s] = 1.0 / (self._variance(r, k, s)[0] * tau)
        return w

    def log_likelihood(self, r: np.ndarray) -> float:
        """The blocks' Gaussian log-likelihood at their variances (each profiled
        where above its floor)."""
        total = 0.0
        for k, (s, tau) in enumerate(zip(self.slices, self.tau)):
            v, mean = self._variance(r, k, s)
            total -= r[s].size / (2.0 * tau) * (math.log(2.0 * math.pi * v) + mean / v)
        return total


@dataclasses.dataclass(frozen=True)
class Posterior:
    """The Laplace posterior over the active unknowns: ``mean`` (p,) (the optimum,
    inactive entries as fitted), ``cov`` (p, p) (zero outside the active block),
    ``log_evidence``, ``log_likelihood``."""

    mean: np.ndarray
    cov: np.ndarray
    log_evidence: float
    log_likelihood: float

    def samples(self, n: int, seed: int = 0) -> np.ndarray:
        """(n, p) draws from the posterior."""
        rng = np.random.default_rng(seed)
        w, v = np.linalg.eigh(self.cov)
        root = v * np.sqrt(np.clip(w, 0.0, None))
        return self.mean + rng.standard_normal((n, self.mean.size)) @ root.T


def laplace(theta: np.ndarray, r: np.ndarray, jac: np.ndarray, active: np.ndarray,
            noise: NoiseModel) -> Posterior:
    """The posterior at ``theta`` from the residual ``r`` (n,) and its Jacobian
    (n, p), over the ``active`` (p,) bool entries."""
    theta = np.asarray(theta, float)
    j = np.asarray(jac, float)[:, active]
    w = noise.weights(r)
    prior = 1.0 / PRIOR_SD**2
    h = (j * w[:, None]).T @ j + prior * np.eye(j.shape[1])
    sign, logdet = np.linalg.slogdet(h)
    k = int(active.sum())
    t = theta[active]
    log_prior = float(-0.5 * prior * t @ t - 0.5 * k * math.log(2 * math.pi * PRIOR_SD**2))
    log_l = noise.log_likelihood(r)
    log_z = log_l + log_prior + 0.5 * k * math.log(2 * math.pi) - 0.5 * logdet
    cov = np.zeros((theta.size, theta.size))
    cov[np.ix_(active, active)] = np.linalg.inv(h)
    return Posterior(theta, cov, float(log_z) if sign > 0 else -math.inf, log_l)
