"""The optimisers of the inversion: optax's L-BFGS, vmapped over starts, and a
Levenberg-Marquardt polish on the residual's Jacobian.

The objective of ``theta`` is ``0.5 |r(theta)|^2 + 0.5 |theta / PRIOR_SD|^2`` (the
negative log posterior up to a constant, ``inverse.problem``). L-BFGS (with
optax's zoom line search) does the travelling from the starts against the
low-passed records; Levenberg-Marquardt (Gauss-Newton with an adaptive damping,
on the forward-mode Jacobian: 8 to 17 unknowns) converges each start on the raw
records and gives the optimum the Laplace posterior is taken at. On a 15 m shaft
(120 nodes, 380 steps, 6 starts) 80 L-BFGS steps take 3.6 s and 30 LM steps
0.1 s, to a lower objective. Both are compiled once
per problem: the defect mask and the smoothing width are traced arguments.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from inverse.problem import PRIOR_SD


def make_objective(residual):
    def objective(theta, mask, smooth):
        r = residual(theta, mask, smooth)
        return 0.5 * jnp.sum(r**2) + 0.5 * jnp.sum((theta / PRIOR_SD) ** 2)
    return objective


def make_lbfgs(objective, iterations: int):
    """``run(thetas (S, p), mask, smooth) -> (thetas, values (S,))``: L-BFGS from
    each row, ``iterations`` steps, vmapped over the rows."""
    opt = optax.lbfgs()

    def one(theta, mask, smooth):
        fun = lambda x: objective(x, mask, smooth)
        value_and_grad = optax.value_and_grad_from_state(fun)

        def body(carry, _):
            x, state = carry
            value, grad = value_and_grad(x, state=state)
            updates, state = opt.update(grad, state, x, value=value, grad=grad,
                                        value_fn=fun)
            return (optax.apply_updates(x, updates), state), value

        (x, _), _ = jax.lax.scan(body, (theta, opt.init(theta)), None,
                                 length=iterations)
        return x, fun(x)

    return jax.jit(jax.vmap(one, in_axes=(0, None, None)))


def make_polish(residual, steps: int = 30):
    """``(polish_many, jacobian)``: ``polish_many(thetas, mask, active) ->
    thetas``, ``steps`` Levenberg-Marquardt steps from each row on the residual
    and the prior over the ``active`` entries only (the others held);
    ``jacobian(theta, mask, smooth)`` the residual's."""
    jac = jax.jacfwd(residual)
    prior = 1.0 / PRIOR_SD**2

    def cost(theta, mask):
        r = residual(theta, mask, 0.0)
        return 0.5 * jnp.sum(r**2) + 0.5 * prior * jnp.sum(theta**2)

    def body(carry, _):
        theta, lam, mask, active = carry
        r = residual(theta, mask, 0.0)
        j = jac(theta, mask, 0.0) * active[None, :]
        h = j.T @ j + prior * jnp.diag(active)
        g = j.T @ r + prior * theta * active
        eye = jnp.diag(jnp.where(active > 0, 1.0, 0.0))
        hold = jnp.diag(1.0 - active)
        step = jnp.linalg.solve(h + lam * eye * (1.0 + jnp.diag(h)) + hold, -g)
        trial = theta + step
        better = cost(trial, mask) < cost(theta, mask)
        theta = jnp.where(better, trial, theta)
        lam = jnp.where(better, lam * 0.3, lam * 10.0)
        return (theta, lam, mask, active), None

    def polish(theta, mask, active):
        carry = (theta, jnp.asarray(1e-3, theta.dtype), mask, active.astype(theta.dtype))
        (theta, *_), _ = jax.lax.scan(body, carry, None, length=steps)
        return theta

    many = jax.vmap(polish, in_axes=(0, None, None))
    return jax.jit(many), jax.jit(jac)
