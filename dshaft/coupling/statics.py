"""Quasi-static increments of a bonded lattice: small-strain, matrix-free, differentiable.

Curing stresses build up over days from strains of 1e-4, so each output interval is
one linear increment of the bond lattice (the bond law of
``dshaft.contacts.bonds`` linearised about the reference lattice: a bond's tension
``t = k (e - L0 eps)``, with ``e = n . (u_j - u_i)`` its elongation, ``n`` its unit
vector and ``eps`` the strain of its rest length). Over an interval the stiffness
is the current one (hypo-elastic ageing) and the rest-length strain changes by
``deps`` (thermal strain, shrinkage), so that

    K du = B^T t_old - B^T (k L0 deps),   t = t_old + k (B du - L0 deps),

with ``K = B^T diag(k) B`` on the free degrees of freedom (``mask``) and ``B^T t``
the nodal forces of bond tensions (``nodal``, a tension pulling its ends
together), solved by
preconditioned conjugate gradients (Jacobi). The first term is zero when ``t_old``
is in equilibrium; it is what carries the force of a bond that has just broken
onto the others. ``lax.custom_linear_solve`` makes the solve differentiable by
the implicit-function theorem (the transposed solve is the same CG), so gradients
through a history of increments cost a CG solve per increment, not a tape of CG
iterations.

Why not dynamic relaxation: DR's iterations grow with omega_max / omega_1, the
ratio of the lattice's fastest mode to its slowest, which for a 10 m shaft at 5-10
cm (100-200 layers along the axis, a soil 800 times softer than the concrete
around it) is in the hundreds to thousands even with Underwood's adaptive damping
(``dshaft.relax``: about that many iterations per decade of residual); CG's grow
with the square root of the condition number of the Jacobi-scaled operator, and
it stops at a relative residual, 1e-8 here, rather than on a damped residual. The
CG counts per interval are in ``dshaft bench --sections curing``; DR was not timed
on the same increment.

Cracking (``increment``): after the solve, the bonds a criterion names break
(``dshaft.coupling.curing``'s: the local principal stress against the strength),
their force is released onto the lattice by a further solve, and the test is
repeated ``rounds`` times (a cascade within the interval). A broken bond carries
nothing afterwards, open or closed.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.scene import StaticArrays

# Stiffness of a tiny spring to ground on every free degree of freedom, relative to
# the mean diagonal: a node whose bonds have all broken stays determined.
REGULARISATION = 1e-12


@dataclasses.dataclass(frozen=True, eq=False)
class Frame(StaticArrays):
    """The static bond table of a lattice for ``increment``.

    bond_i, bond_j: (B,) node indices; unit: (B, 3) unit vectors i -> j; length:
    rest length L0, m; mask: (N, 3) 1.0 for a free degree of freedom, 0.0 for a
    held one (supports, symmetry planes).
    """

    bond_i: np.ndarray
    bond_j: np.ndarray
    unit: np.ndarray
    length: float
    mask: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.mask.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bond_i.shape[0])


def elongation(frame: Frame, u):
    """``e = n . (u_j - u_i)``, (B,) m, of displacements ``u`` (N, 3)."""
    n = jnp.asarray(frame.unit, u.dtype)
    return jnp.sum(n * (u[frame.bond_j] - u[frame.bond_i]), axis=1)


def nodal(frame: Frame, t):
    """``B^T t``: the nodal forces (N, 3) of bond tensions ``t`` (B,), on the free
    degrees of freedom (a tension pulls i towards j)."""
    f = t[:, None] * jnp.asarray(frame.unit, t.dtype)
    out = jnp.zeros((frame.n_nodes, 3), t.dtype)
    out = out.at[frame.bond_i].add(f).at[frame.bond_j].add(-f)
    return out * jnp.asarray(frame.mask, t.dtype)


def stiffness_diagonal(frame: Frame, k):
    """diag(K), (N, 3): sum of ``k n_c^2`` over a node's bonds."""
    n2 = jnp.asarray(frame.unit, k.dtype) ** 2
    g = k[:, None] * n2
    out = jnp.zeros((frame.n_nodes, 3), k.dtype)
    return out.at[frame.bond_i].add(g).at[frame.bond_j].add(g)


class Solve(NamedTuple):
    displacement: jax.Array  # (N, 3) m
    iterations: jax.Array  # CG iterations used
    residual: jax.Array  # final ||r|| / ||b||


def _pcg(matvec, b, x0, precond, tol, max_iterations):
    """Preconditioned CG from ``x0``; (x, iterations, relative residual)."""
    norm_b = jnp.sqrt(jnp.vdot(b, b))
    scale = jnp.where(norm_b > 0, norm_b, 1.0)
    r = b - matvec(x0)
    z = precond * r
    state = (x0, r, z, z, jnp.vdot(r, z), 0)

    def cond(s):
        return (jnp.sqrt(jnp.vdot(s[1], s[1])) > tol * scale) & (s[5] < max_iterations)

    def body(s):
        x, r, z, p, rz, k = s
        q = matvec(p)
        a = rz / jnp.vdot(p, q)
        x, r = x + a * p, r - a * q
        z = precond * r
        rz_new = jnp.vdot(r, z)
        return x, r, z, z + (rz_new / rz) * p, rz_new, k + 1

    x, r, _, _, _, k = jax.lax.while_loop(cond, body, state)
    return x, k, jnp.sqrt(jnp.vdot(r, r)) / scale


def solve(frame: Frame, k, b, tol=1e-8, max_iterations=5000, guess=None) -> Solve:
    """``K x = b`` for bond stiffnesses ``k`` (B,) N/m and forces ``b`` (N, 3) N on
    the free degrees of freedom; differentiable in ``k`` and ``b`` (implicit).
    ``guess``: where CG starts (e.g. the last interval's solution; not
    differentiated)."""
    mask = jnp.asarray(frame.mask, k.dtype)
    diag = stiffness_diagonal(frame, k) * mask
    floor = REGULARISATION * jnp.maximum(jnp.mean(diag), 1e-300)
    start = (jnp.zeros_like(b) if guess is None
             else jax.lax.stop_gradient(guess) * mask)

    def matvec(v):  # K on the free DOFs (M K M), the identity on held ones: symmetric
        free = v * mask
        return (nodal(frame, -k * elongation(frame, free)) + floor * free) * mask + (
            1.0 - mask) * v

    precond = jax.lax.stop_gradient(jnp.where(mask > 0, 1.0 / (diag + floor), 1.0))

    def run(mv, rhs):
        x, its, res = _pcg(mv, rhs, start, precond, tol, max_iterations)
        return x, (its, res)

    x, (its, res) = jax.lax.custom_linear_solve(matvec, b * mask, run, symmetric=True,
                                                has_aux=True)

    return Solve(x, its, res)


class Increment(NamedTuple):
    tension: jax.Array  # (B,) N after the interval
    displacement: jax.Array  # (N, 3) m, total
    broken: jax.Array  # (B,) bool, broken so far
    iterations: jax.Array  # CG iterations of the interval (all solves)
    residual: jax.Array  # the worst relative CG residual of the interval
    step: jax.Array  # (N, 3) m, the interval's first solve (the next one's guess)


def increment(frame: Frame, tension, displacement, broken, k, deps, breaks_fn=None,
              rounds: int = 3, tol=1e-8, max_iterations=5000,
              guess=None) -> Increment:
    """One interval: the rest-length strains change by ``deps`` (B,) at the bond
    stiffnesses ``k`` (B,) N/m; then ``breaks_fn(t, broken) -> (B,) bool`` names the
    bonds that break, whose force is released by a further solve, ``rounds`` times
    (see the module docstring). ``tension`` (B,) N and ``broken`` (B,) bool are the
    state before the interval, ``displacement`` (N, 3) m the total displacement;
    ``guess`` a start for the first solve (the last interval's step: successive
    intervals of a curing history load the lattice alike)."""
    k = jnp.where(broken, 0.0, k)
    load = k * frame.length * deps
    rhs = nodal(frame, tension) - nodal(frame, load)
    s = solve(frame, k, rhs, tol, max_iterations, guess)
    step = s.displacement
    t = tension + k * elongation(frame, s.displacement) - load
    u = displacement + s.displacement
    its, res = s.iterations, s.residual
    for _ in range(rounds if breaks_fn is not None else 0):
        broken = broken | breaks_fn(t, broken)
        k = jnp.where(broken, 0.0, k)
        t = jnp.where(broken, 0.0, t)
        s = solve(frame, k, nodal(frame, t), tol, max_iterations)
        t = t + k * elongation(frame, s.displacement)
        u = u + s.displacement
        its, res = its + s.iterations, jnp.maximum(res, s.residual)
    return Increment(t, u, broken, its, res, step)
