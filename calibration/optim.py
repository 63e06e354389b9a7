"""The one optimisation loop step of every calibration fit (optax, in log space).

Unknowns live in unconstrained log space (DESIGN.md: calibrate in unconstrained
space): a positive quantity ``x`` is ``log x``, so that steps are relative and the
problem is well conditioned (every lattice speed scales as ``sqrt(stiffness/m)``).
The stiffness fits use ``theta = (log kn, log(ks/kn))``, or ``log kn`` alone when
``ks`` is held; the restitution fit ``theta = (log zeta,)``. A coordinate may have
bounds (``Bounds``, ``+-inf`` for none): the ratio ``ks/kn`` is kept in
[``KS_RATIO_MIN``, ``KS_RATIO_MAX``] by projection (clipping after the step), not by a
sigmoid, so that an unreachable target shows as a coordinate pinned at its bound
(which the fits report as infeasible) instead of a vanishing gradient.

Every fit takes the same step, ``gn_step``:

1. a coordinate at a bound whose Gauss-Newton direction points out of the box is
   frozen (its Jacobian column set to zero: a zero step there);
2. the optax chain of ``make_optimizer``: the Levenberg-damped Gauss-Newton step
   ``-(J^T J + mu diag(J^T J))^-1 J^T r`` (``gauss_newton``), or Adam on
   ``1/2 |r|^2``, then ``optax.clip(max_log_step)``: the trust region, at most a
   factor ``e^max_log_step`` per iteration (``MAX_LOG_STEP`` for the stiffness fits);
3. projection onto the bounds.

A fit has converged when every relative error ``|c/c_target - 1| = |expm1(r)|`` of
the residuals ``r = log(c/c_target)`` is at most ``tol`` (``converged``). The step is
written in ``jax.numpy``: the host loops (``fit_wave_speeds``, ``fit_restitution``)
call it eagerly, the batched fit (``fit_wave_speeds_batch``) inside ``jit(vmap)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from dshaft import checks

KS_RATIO_MIN = 1e-4
KS_RATIO_MAX = 1e2
LOG_RATIO_BOUNDS = (math.log(KS_RATIO_MIN), math.log(KS_RATIO_MAX))
MAX_LOG_STEP = 2.0  # trust region of the stiffness fits (single and batched)
TOL = 1e-3  # default relative speed tolerance of the stiffness fits
OPTIMIZERS = ("gauss-newton", "adam")
_AT_BOUND = 1e-9  # how close to a bound (in log space) counts as on it


class Bounds(NamedTuple):
    """Lower and upper bounds of each coordinate of ``theta`` (``+-inf``: none)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]


class Step(NamedTuple):
    """One ``gn_step``: the new ``theta`` and optimiser state, and ``pinned`` (int,
    one per coordinate): -1 / +1 for a coordinate frozen at its lower / upper bound
    in this step, 0 for a free one."""

    theta: jax.Array
    opt_state: optax.OptState
    pinned: jax.Array


def unbounded(n: int) -> Bounds:
    """Bounds of ``n`` free coordinates."""
    return Bounds((-math.inf,) * n, (math.inf,) * n)


def stiffness_bounds(fit_ks: bool) -> Bounds:
    """Bounds of the stiffness unknowns: ``log kn`` free, ``log(ks/kn)`` in the
    ratio box when ``ks`` is fitted."""
    if not fit_ks:
        return unbounded(1)
    return Bounds((-math.inf, LOG_RATIO_BOUNDS[0]), (math.inf, LOG_RATIO_BOUNDS[1]))


def stiffness_theta(kn, ks=None) -> np.ndarray:
    """``theta`` (float64 numpy, coordinates on the last axis) of a starting point
    ``kn`` (N/m), and ``ks`` too when given, the ratio projected onto its bounds;
    ``kn`` and ``ks`` may be arrays (one start per target)."""
    kn = np.asarray(kn, float)
    if ks is None:
        return np.log(kn)[..., None]
    ratio = np.clip(np.log(np.asarray(ks, float) / kn), *LOG_RATIO_BOUNDS)
    return np.stack([np.log(kn), ratio], axis=-1)


def stiffness_from_theta(theta, fixed_ks=None):
    """(kn, ks), N/m, from ``theta``; ``ks = fixed_ks`` when the shear stiffness is
    held (``theta`` then has one coordinate). Traceable; numpy in, numpy out."""
    xp = np if isinstance(theta, np.ndarray) else jnp
    kn = xp.exp(theta[..., 0])
    ks = kn * xp.exp(theta[..., 1]) if fixed_ks is None else fixed_ks
    return kn, ks


def gauss_newton(damping: float = 1e-8) -> optax.GradientTransformationExtraArgs:
    """optax transformation: replace the gradient by the Gauss-Newton step.

    ``update(grads, state, params, jacobian=J (m, n), residual=r (m,))`` returns
    ``-(J^T J + mu diag(J^T J) + eps I)^-1 J^T r``. Columns of J set to zero (inactive
    coordinates at a bound) give a zero step in that coordinate.
    """

    def init(params):
        del params
        return optax.EmptyState()

    def update(updates, state, params=None, *, jacobian, residual, **extra):
        del updates, params, extra
        jtj = jacobian.T @ jacobian
        scale = jnp.maximum(jnp.max(jnp.diag(jtj)), 1e-30)
        lhs = jtj + damping * jnp.diag(jnp.diag(jtj)) + 1e-12 * scale * jnp.eye(
            jtj.shape[0], dtype=jtj.dtype)
        return -jnp.linalg.solve(lhs, jacobian.T @ residual), state

    return optax.GradientTransformationExtraArgs(init, update)


def make_optimizer(name="gauss-newton", max_log_step: float = MAX_LOG_STEP,
                   learning_rate: float = 0.1) -> optax.GradientTransformation:
    """The optax chain of the fits: "gauss-newton" or "adam", each followed by the
    trust region ``optax.clip(max_log_step)``; an optax transformation is used as
    it is."""
    if isinstance(name, optax.GradientTransformation):
        return name
    checks.choice("optimizer", name, list(OPTIMIZERS))
    checks.positive("max_log_step", max_log_step)
    first = optax.adam(learning_rate) if name == "adam" else gauss_newton()
    return optax.chain(first, optax.clip(max_log_step))


def relative_error(residual) -> jax.Array:
    """``|c/c_target - 1|`` of log residuals ``r = log(c/c_target)``."""
    return jnp.abs(jnp.expm1(residual))


def converged(residual, tol: float) -> jax.Array:
    """Whether every relative error of ``residual`` is within ``tol`` (traceable)."""
    return jnp.max(relative_error(residual)) <= tol


def bound_side(theta, bounds: Bounds) -> jax.Array:
    """-1 / +1 for a coordinate on its lower / upper bound, 0 inside (int)."""
    low = theta <= jnp.asarray(bounds.lower, theta.dtype) + _AT_BOUND
    high = theta >= jnp.asarray(bounds.upper, theta.dtype) - _AT_BOUND
    return jnp.where(low, -1, jnp.where(high, 1, 0))


def gn_step(optimizer: optax.GradientTransformation, opt_state, theta, jacobian,
            residual, bounds: Bounds) -> Step:
    """One step of a fit (see the module docstring): ``theta`` (n,), ``jacobian``
    (m, n) of the residuals ``residual`` (m,) in theta, all of one float dtype."""
    side = bound_side(theta, bounds)
    outward = jnp.sign(gauss_newton().update(None, None, jacobian=jacobian,
                                             residual=residual)[0])
    pinned = jnp.where((side != 0) & (outward == side), side, 0)
    active = jnp.where(pinned == 0, 1.0, 0.0).astype(theta.dtype)
    updates, opt_state = optimizer.update(
        jacobian.T @ residual, opt_state, theta,
        jacobian=jacobian * active[None, :], residual=residual)
    new = jnp.clip(theta + updates * active, jnp.asarray(bounds.lower, theta.dtype),
                   jnp.asarray(bounds.upper, theta.dtype))
    return Step(new, opt_state, pinned)


def progress_bar(enabled: bool, total: int, desc: str = "calibrate"):
    """A tqdm bar over a fit's iterations (on stderr), or None when not enabled."""
    if not enabled:
        return None
    return tqdm(total=total, unit="it", desc=desc, leave=False)
