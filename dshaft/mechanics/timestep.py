"""Critical time step of the central-difference scheme for a mechanics scene.

``h_crit = (2 / omega_max) (sqrt(1 + zeta^2) - zeta)`` (Belytschko's bound for
central differences with damping), where ``omega_max^2`` is the largest eigenvalue
of ``M^-1 K`` over translations and rotations and ``zeta`` the damping ratio of that
mode. ``K`` is assembled from every pair that can carry force: bonds with their
(k_n, k_s) and, for unbonded contacts, the pairs within reach with their linear
stiffness or, for Hertz, the tangent stiffness at the largest overlap the initial
kinetic energy can produce. The foundation's ground springs add ``k_g`` per node
and component to the diagonal of ``K`` (its dashpots are left out: they only
damp). Per-bond stiffness and damping are (B,) arrays like any other.

``omega_max`` costs O(N + B) time and memory and runs on the default device (the
one the scene runs on): Lanczos iteration on ``M^-1/2 K M^-1/2`` whose products
``K v`` are segment sums over the pairs (no matrix), ``_CHUNK`` products per jitted
call (the host reads their coefficients and decides whether to go on), and beside
it a rigorous upper bound, the largest eigenvalue of the per-node 3x3 blocks of a
directional Gershgorin bound (``_bound``). The bound is exact for the bulk of a
uniform lattice (8 k/m for FCC with central springs, 4 k/m for a chain), so there
the iteration stops as soon as its Ritz value (a lower bound) comes within
``BOUND_TOL`` of it, and the bound is the estimate; elsewhere the iteration runs to
convergence or to ``iterations`` products, as it always has. Either way
``omega_max`` carries a 2 % margin over the estimate, checked against the 1D
chain's exact ``h_crit = sqrt(m/k)`` and dense eigenvalues in the tests. On the
device the arrays are padded to a few lengths per octave (``_bucket``), so scenes
of nearby sizes share one compiled program; scenes of fewer than
``DEVICE_PAIRS`` pairs iterate in numpy on the host, the same steps, faster there
than a compile.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import neighbors
from dshaft._util import concrete
from dshaft.contacts import LAWS, bonds
from dshaft.errors import StabilityError

# The relative gap between the Ritz value and the upper bound at which the bound is
# taken as the estimate: the top of the spectrum is then known to within it (and
# the bound, the safe side, is what is used).
BOUND_TOL = 0.01


def _contact_candidates(config):
    """(i, j, unit vector) of every unbonded pair within reach at the start:
    closer than 1.5 (r_i + r_j), found in O(N) by ``neighbors.pairs_within``."""
    ref = config.reference
    i, j = neighbors.pairs_within(config.radius, ref, 1.5)
    diff = ref[j] - ref[i]
    return i, j, diff / np.linalg.norm(diff, axis=1, keepdims=True)


def _pairs(config, params, velocity):
    """(i, j, n, kn, ks, mass) for every pair that can carry force: the bonds with
    their stiffness, and the contact candidates with the stiffness their law says
    they can reach (``ContactLaw.pair_stiffness``)."""
    mass = np.broadcast_to(concrete(params["mass"]), (config.n_particles,))
    rows = []
    if config.n_bonds:
        vec = config.bond_vector
        unit = vec / np.linalg.norm(vec, axis=1, keepdims=True)
        kn, ks = bonds.pair_stiffness(config, params)
        rows.append((config.bond_i, config.bond_j, unit, kn, ks))
    if config.contact != "none":
        i, j, unit = _contact_candidates(config)
        kn, ks = LAWS[config.contact].pair_stiffness(config, params, i, j, mass, velocity)
        rows.append((i, j, unit, kn, ks))
    if not rows:  # (no pairs: only the foundation's springs, if any, hold the nodes)
        none = np.zeros(0, np.int64)
        return none, none, np.zeros((0, 3)), np.zeros(0), np.zeros(0), mass
    i = np.concatenate([r[0] for r in rows])
    j = np.concatenate([r[1] for r in rows])
    n = np.concatenate([r[2] for r in rows])
    kn = np.concatenate([r[3] for r in rows]).astype(float)
    ks = np.concatenate([np.broadcast_to(r[4], r[3].shape) for r in rows]).astype(float)
    return i, j, n, kn, ks, mass


def _ground_stiffness(config, params):
    """(N, 3) stiffness of the foundation's ground springs, N/m, or None."""
    if not getattr(config, "ground", False):
        return None
    k = np.asarray(concrete(params["ground_stiffness"]), float)
    return np.broadcast_to(k[:, None] if k.ndim == 1 else k, (config.n_particles, 3))


def _bucket(n: int) -> int:
    """The padded length of an axis of ``n``: at most an eighth more (8 sizes per
    octave), so that scenes of nearby sizes share one compiled program."""
    if n <= 64:
        return 64
    step = 1 << (n.bit_length() - 4)
    return -(-n // step) * step


def padded_sizes(n_nodes: int, n_pairs: int) -> tuple[int, int]:
    """(nodes, pairs) of the device's arrays for a scene: at least one padding node
    (the padding pairs join it to itself), each padded to its ``_bucket``."""
    return _bucket(n_nodes + 1), _bucket(n_pairs)


def _pad(x, size: int, dtype, value=0) -> np.ndarray:
    """``x`` as ``dtype``, padded along its first axis to ``size`` with ``value``
    (one copy)."""
    x = np.asarray(x)
    out = np.empty((size,) + x.shape[1:], dtype)
    out[:x.shape[0]] = x
    out[x.shape[0]:] = value
    return out


def _compact(x: np.ndarray) -> np.ndarray:
    """``x`` (B,), or its one value as (1,) where all are equal (uniform stiffness
    goes to the device as one number)."""
    return x[:1] if x.size and x.min() == x.max() else x


class _Operator(NamedTuple):
    """``M^-1/2 K M^-1/2`` on the free DOFs, as arrays (numpy, or jax on the
    device): the pairs ``i, j`` with unit vector ``n`` (i to j), ``kn`` and ``ks``
    ((B,), or (1,) where uniform); per node ``s_u = 1/sqrt(mass)``, ``s_w =
    1/sqrt(inertia)``, ``radius``, ``free`` (1.0 on free nodes, 0 on fixed and
    padding ones) and ``ground`` (N, 3), the ground springs' stiffness. Padding
    pairs join a padding node (fixed) to itself: they add nothing."""

    i: Any
    j: Any
    n: Any
    kn: Any
    ks: Any
    s_u: Any
    s_w: Any
    radius: Any
    free: Any
    ground: Any


def _np_segment_sum(values, index, n_nodes):
    # Sum rows of ``values`` into their nodes (np.add.at is ~50x slower).
    if values.ndim == 1:
        return np.bincount(index, weights=values, minlength=n_nodes)
    return np.stack([np.bincount(index, weights=values[:, k], minlength=n_nodes)
                     for k in range(values.shape[1])], axis=1)


def _jnp_segment_sum(values, index, n_nodes):
    return jax.ops.segment_sum(values, index, n_nodes)


_PAIR_FIELDS = ("i", "j", "n", "kn", "ks")
# Pairs per part on the device: the temporaries of a product are a part's.
_PART = 1 << 17


def _over_pairs(xp, fn, op: _Operator, part: int):
    """The sum of ``fn(part)`` (a tuple of node arrays) over the parts of the pairs:
    on the device up to 8 equal parts of at least ``part`` pairs, one at a time
    (a lax loop); in numpy all pairs at once."""
    n_pairs = op.i.shape[0]
    parts = 1
    while (xp is jnp and parts < 8 and n_pairs % (2 * parts) == 0
           and n_pairs // (2 * parts) >= part):
        parts *= 2
    if parts == 1:
        return fn(op)
    size = n_pairs // parts

    def part(b):
        return op._replace(**{
            k: (jax.lax.dynamic_slice_in_dim(getattr(op, k), b * size, size)
                if getattr(op, k).shape[0] == n_pairs else getattr(op, k))
            for k in _PAIR_FIELDS})

    return jax.lax.fori_loop(
        1, parts, lambda b, acc: tuple(x + y for x, y in zip(acc, fn(part(b)))),
        fn(part(0)))


def _apply(xp, segment_sum, op: _Operator, u, w, rot: bool, part: int = _PART):
    """The product of the operator with (u, w), (N, 3) each (w ignored without
    rotations)."""
    n_nodes = u.shape[0]
    du = u * op.s_u[:, None]
    dw = w * op.s_w[:, None]

    def pairs(p):
        delta = du[p.j] - du[p.i]
        if rot:
            rn_i = op.radius[p.i][:, None] * p.n
            rn_j = op.radius[p.j][:, None] * p.n
            delta = delta - xp.cross(dw[p.j], rn_j) - xp.cross(dw[p.i], rn_i)
        dn = xp.sum(delta * p.n, 1, keepdims=True)
        ft = p.ks[:, None] * (delta - dn * p.n)
        f = p.kn[:, None] * dn * p.n + ft  # force on i
        on_u = segment_sum(f, p.j, n_nodes) - segment_sum(f, p.i, n_nodes)
        if not rot:
            return (on_u,)
        return on_u, -(segment_sum(xp.cross(rn_i, ft), p.i, n_nodes)
                       + segment_sum(xp.cross(rn_j, ft), p.j, n_nodes))

    sums = _over_pairs(xp, pairs, op, part)
    out_u = (sums[0] + op.ground * du) * (op.s_u * op.free)[:, None]
    if not rot:
        return out_u, w
    return out_u, sums[1] * (op.s_w * op.free)[:, None]


def _top_eigenvalue(xp, a11, a22, a33, a12, a13, a23):
    """Largest eigenvalue of symmetric 3x3 matrices from their six entries (the
    trigonometric closed form; exact where two or three coincide)."""
    q = (a11 + a22 + a33) / 3.0
    b11, b22, b33 = a11 - q, a22 - q, a33 - q
    p = xp.sqrt((b11**2 + b22**2 + b33**2 + 2.0 * (a12**2 + a13**2 + a23**2)) / 6.0)
    det = (b11 * (b22 * b33 - a23**2) - a12 * (a12 * b33 - a23 * a13)
           + a13 * (a12 * a23 - b22 * a13))
    r = xp.clip(det / (2.0 * xp.where(p > 0, p, 1.0) ** 3), -1.0, 1.0)
    return q + 2.0 * p * xp.cos(xp.arccos(r) / 3.0)


def _node_blocks(xp, segment_sum, i, j, c_i, c_j, d_i, d_j, n, n_nodes):
    """Per node, sum over its pairs of ``c I + d n n^T`` (``c_i``, ``d_i`` on the
    pairs' i ends, ``c_j``, ``d_j`` on their j ends): (iso (N,), [xx, yy, zz, xy,
    xz, yz] of the directional part, (N,) each). One (B,) array at a time."""

    def both(on_i, on_j):
        return segment_sum(on_i, i, n_nodes) + segment_sum(on_j, j, n_nodes)

    parts = []
    for a, b in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
        nn = n[:, a] * n[:, b]
        parts.append(both(d_i * nn, d_j * nn))
    return both(c_i, c_j), parts


def _bound(xp, segment_sum, op: _Operator, rot: bool, part: int = _PART):
    """A rigorous upper bound on lambda_max of the operator.

    With v = M^1/2 u, each pair's energy ``k |sum_x A_x v_x|^2`` (x: the free DOF
    blocks it couples, A_x the 3x3 map of each) is at most ``sum_x (S / a_x) k
    |A_x v_x|^2`` (Cauchy-Schwarz, a_x = |A_x|, S the sum of the a_x), so lambda_max
    is at most the largest eigenvalue of the per-node 3x3 blocks these terms add up
    to (plus the ground springs, exactly). Tight for the bulk of a uniform lattice
    with central springs (8 k/m on FCC, 4 k/m on a chain)."""
    n_nodes = op.s_u.shape[0]

    def pairs(p):
        a_i, a_j = op.s_u[p.i] * op.free[p.i], op.s_u[p.j] * op.free[p.j]
        shear_sum = a_i + a_j
        if rot:
            r_i = op.radius[p.i] * op.s_w[p.i] * op.free[p.i]
            r_j = op.radius[p.j] * op.s_w[p.j] * op.free[p.j]
            shear_sum = shear_sum + r_i + r_j
        normal, shear = p.kn * (a_i + a_j), p.ks * shear_sum
        # translations: s (kn S_n n n^T + ks S_s (I - n n^T))
        iso, m = _node_blocks(xp, segment_sum, p.i, p.j, a_i * shear, a_j * shear,
                              a_i * (normal - shear), a_j * (normal - shear), p.n,
                              n_nodes)
        if not rot:
            return (iso, *m)
        # rotations: the lever arm's share of ks S_s (I - n n^T)
        c_i, c_j = r_i * shear, r_j * shear
        iso_w, m_w = _node_blocks(xp, segment_sum, p.i, p.j, c_i, c_j, -c_i, -c_j, p.n,
                                  n_nodes)
        return (iso, *m, iso_w, *m_w)

    sums = _over_pairs(xp, pairs, op, part)
    iso, m = sums[0], sums[1:7]
    g = op.ground * (op.s_u**2)[:, None]
    top = _top_eigenvalue(xp, iso + m[0] + g[:, 0], iso + m[1] + g[:, 1],
                          iso + m[2] + g[:, 2], m[3], m[4], m[5])
    bound = xp.max(top * op.free)
    if rot:
        iso, m = sums[7], sums[8:]
        top = _top_eigenvalue(xp, iso + m[0], iso + m[1], iso + m[2], m[3], m[4], m[5])
        bound = xp.maximum(bound, xp.max(top * op.free))
    return bound


def _lanczos_step(xp, segment_sum, op, rot, q, q_prev, beta, part: int = _PART):
    """One Lanczos step: (next q, q, alpha, beta) from q, its predecessor and the
    previous beta."""
    kq = _apply(xp, segment_sum, op, q[0], q[1], rot, part)
    z = [x - beta * y for x, y in zip(kq, q_prev)]
    alpha = xp.vdot(q[0], z[0]) + (xp.vdot(q[1], z[1]) if rot else 0.0)
    z = [x - alpha * y for x, y in zip(z, q)]
    beta_new = xp.sqrt(xp.vdot(z[0], z[0]) + (xp.vdot(z[1], z[1]) if rot else 0.0))
    scale = xp.where(beta_new > 0, beta_new, 1.0)  # (a breakdown ends the iteration)
    return (z[0] / scale, z[1] / scale), q, alpha, beta_new


# Products per device call: the host reads the chunk's Lanczos coefficients and
# decides whether to go on, a few round trips per estimate.
_CHUNK = 4


@functools.partial(jax.jit, static_argnames=("rot", "part"))
def _device_chunk(op: _Operator, q, q_prev, beta, first, rot: bool, part: int):
    """``_CHUNK`` Lanczos steps on the device, and the bound when ``first``: (q,
    q_prev, beta, alphas, betas, bound or 0); ``part``: pairs per part
    (``_over_pairs``)."""

    def body(k, c):
        q, q_prev, beta, alphas, betas = c
        q, q_prev, alpha, beta = _lanczos_step(jnp, _jnp_segment_sum, op, rot, q,
                                               q_prev, beta, part)
        return q, q_prev, beta, alphas.at[k].set(alpha), betas.at[k].set(beta)

    none = jnp.zeros(_CHUNK, beta.dtype)
    bound = jax.lax.cond(first, lambda: _bound(jnp, _jnp_segment_sum, op, rot, part)
                         .astype(beta.dtype), lambda: jnp.zeros((), beta.dtype))
    return *jax.lax.fori_loop(0, _CHUNK, body, (q, q_prev, beta, none, none)), bound


# Below this many pairs the host (numpy) does the iteration: it is faster there
# than compiling it (a fraction of a second per array size).
DEVICE_PAIRS = 1 << 16


def _operator(config, params, pairs, device: bool, seed: int = 0):
    """(``_Operator``, start vector (u, w)) in float64 numpy, or for the device in
    the working float dtype and padded (``_bucket``); None when nothing is free."""
    i, j, n, kn, ks, mass = pairs
    n_nodes = config.n_particles
    radius = np.asarray(config.radius, float)
    free = ~np.asarray(config.fixed)
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n_nodes, 3)) * free[:, None]
    w = (rng.standard_normal((n_nodes, 3)) * free[:, None] if config.rotations
         else np.zeros_like(u))
    norm = np.sqrt(np.sum(u**2) + np.sum(w**2))
    if norm == 0:
        return None
    ground = _ground_stiffness(config, params)
    ground = np.zeros((n_nodes, 3)) if ground is None else ground
    s_u = 1.0 / np.sqrt(mass)
    s_w = 1.0 / np.sqrt(0.4 * mass * radius**2)
    if not device:
        return (_Operator(i, j, n, kn, ks, s_u, s_w, radius, free.astype(float), ground),
                (u / norm, w / norm))
    dtype = np.float64 if jax.config.jax_enable_x64 else np.float32
    size, n_pairs = padded_sizes(n_nodes, len(i))
    kn, ks = _compact(kn), _compact(ks)
    op = _Operator(
        _pad(i, n_pairs, np.int32, n_nodes), _pad(j, n_pairs, np.int32, n_nodes),
        _pad(n, n_pairs, dtype),
        kn.astype(dtype) if kn.size == 1 else _pad(kn, n_pairs, dtype),
        ks.astype(dtype) if ks.size == 1 else _pad(ks, n_pairs, dtype),
        _pad(s_u, size, dtype, 1.0), _pad(s_w, size, dtype, 1.0), _pad(radius, size, dtype),
        _pad(free, size, dtype), _pad(ground, size, dtype))
    return op, (_pad(u / norm, size, dtype), _pad(w / norm, size, dtype))


def omega_max(config, params, velocity=None, iterations: int = 80, seed: int = 0,
              pairs=None, info: dict | None = None):
    """Largest natural frequency (rad/s): 1.02 x the Lanczos estimate, or the upper
    bound where the Ritz value came within ``BOUND_TOL`` of it.

    ``velocity`` (N, 3), the initial velocities, sizes the Hertz overlap estimate;
    ``pairs``: ``_pairs(config, params, velocity)`` when the caller has them;
    ``info``: a dict that receives ``lambda`` and ``bound`` (s^-2), ``products``,
    ``by_bound`` (whether the bound ended the iteration) and ``device`` (whether it
    ran on the device rather than in numpy on the host).
    """
    pairs = _pairs(config, params, velocity) if pairs is None else pairs
    device = len(pairs[0]) >= DEVICE_PAIRS
    built = _operator(config, params, pairs, device, seed)
    if built is None:
        return 0.0
    op, q = built
    del built
    rot = bool(config.rotations)
    if device:
        op = jax.device_put(op)  # (once: every chunk reads it; the host copy goes)
        carry = (q, tuple(np.zeros_like(x) for x in q), np.zeros((), q[0].dtype))
        *carry, alphas, betas, bound = _device_chunk(op, *carry, True, rot=rot,
                                                     part=_PART)
        bound = float(bound)

        def steps():
            nonlocal carry, alphas, betas
            while True:
                yield from zip(np.asarray(alphas, float), np.asarray(betas, float))
                *carry, alphas, betas, _ = _device_chunk(op, *carry, False, rot=rot,
                                                         part=_PART)
    else:
        bound = float(_bound(np, _np_segment_sum, op, rot))

        def steps():
            state = (q, (np.zeros_like(q[0]), np.zeros_like(q[1])), 0.0)
            while True:
                q_next, q_prev, alpha, beta = _lanczos_step(np, _np_segment_sum, op, rot,
                                                            *state)
                state = (q_next, q_prev, beta)
                yield float(alpha), float(beta)

    # (float32, without jax_enable_x64: the Ritz value settles to its precision)
    tol = 1e-5 if q[0].dtype == np.float32 else 1e-7
    lam, products, by_bound = _ritz(steps(), iterations, bound, tol)
    if info is not None:
        info.update({"lambda": lam, "bound": bound, "products": products,
                     "by_bound": by_bound, "device": device})
    return float(np.sqrt(max(lam, 0.0)) * 1.02)


def _ritz(steps, iterations: int, bound: float, tol: float):
    """(estimate of lambda_max, products used, whether the bound ended it) from the
    Lanczos coefficients ``steps`` yields: the largest Ritz value once it settles
    (relative change below ``tol``), the iteration breaks down or ``iterations``
    products are spent, or the bound once the Ritz value is within ``BOUND_TOL``
    of it."""
    alphas, betas = [], []
    lam = 0.0
    for k, (alpha, beta) in zip(range(iterations), steps):
        alphas.append(alpha)
        ritz = float(np.linalg.eigvalsh(
            np.diag(alphas) + np.diag(betas, 1) + np.diag(betas, -1))[-1])
        if ritz >= (1.0 - BOUND_TOL) * bound:
            return bound, k + 1, True
        if beta <= 1e-12 * abs(alpha) or (k > 5 and abs(ritz - lam) <= tol * ritz):
            return min(ritz, bound), k + 1, False
        lam = ritz
        betas.append(beta)
    return min(lam, bound), len(alphas), False


def modal_damping_ratio(config, params, omega, velocity=None, pairs=None) -> float:
    """Damping ratio of the fastest mode, stiffness-proportional approximation (the
    largest ``damping`` where it is per bond); ``pairs`` as for ``omega_max``."""
    zeta = float(np.max(concrete(params.get("damping", 0.0))))
    if zeta == 0.0 or omega == 0.0:
        return 0.0
    i, j, n, kn, ks, mass = _pairs(config, params, velocity) if pairs is None else pairs
    if not i.size:
        return 0.0
    m_star = mass[i] * mass[j] / (mass[i] + mass[j])
    c_over_k = 2.0 * zeta * np.sqrt(m_star / np.maximum(kn, 1e-300))
    # A bond's dashpot damps a mode by (c/k) omega / 2 at the frequency it takes
    # part in, which is at most its own share of omega_max: a soft bond (soil next
    # to concrete) never sees the stiff region's fastest mode.
    own = np.sqrt(kn / m_star)
    share = own / max(float(own.max()), 1e-300)
    return float(np.max(c_over_k * share) * omega / 2.0)


def _key(config, params, velocity) -> tuple:
    """Everything the critical step depends on besides the layout: the values of
    the parameters that set stiffness, mass and damping (and, for Hertz, the
    initial velocities), as (name, shape, float64 bytes)."""
    names = ["mass", "gravity"] + [p.name for p in bonds.PARAMS]
    if getattr(config, "ground", False):
        names.append("ground_stiffness")
    if config.contact != "none":
        names += [p.name for p in LAWS[config.contact].params]
    values = {name: params[name] for name in dict.fromkeys(names) if name in params}
    if config.contact == "hertz" and velocity is not None:
        values["velocity"] = velocity
    key = []
    for name, value in values.items():
        value = np.asarray(concrete(value), np.float64)
        key.append((name, value.shape, value.tobytes()))
    return tuple(key)


def critical_time_step(config, params, velocity=None) -> float:
    """h_crit of the central-difference scheme for this scene, seconds.

    Cached per scene layout and parameter values (the estimate costs up to
    ``iterations`` sparse products)."""
    return _cached_step(config, _key(config, params, velocity))


@functools.lru_cache(maxsize=256)
def _cached_step(config, key: tuple) -> float:
    values = {name: np.frombuffer(raw, np.float64).reshape(shape)
              for name, shape, raw in key}
    velocity = values.pop("velocity", None)
    return _critical_time_step(config, values, velocity)


def _critical_time_step(config, params, velocity) -> float:
    pairs = _pairs(config, params, velocity)
    omega = omega_max(config, params, velocity, pairs=pairs)
    if omega == 0.0:
        return float("inf")
    zeta = modal_damping_ratio(config, params, omega, velocity, pairs)
    return float(2.0 / omega * (np.sqrt(1.0 + zeta**2) - zeta))


def choose_time_step(config, params, dt, safety: float, velocity=None):
    """(dt to use, critical dt). Refuses a dt above the critical step."""
    h_crit = critical_time_step(config, params, velocity)
    if dt is None:
        if not np.isfinite(h_crit):
            raise StabilityError(
                "dt=None: this scene has no stiffness to derive a time step from; "
                "pass dt explicitly"
            )
        return safety * h_crit, h_crit
    dt_value = float(concrete(dt))
    if not dt_value > 0:
        raise StabilityError(f"dt={dt_value!r} must be > 0 (seconds)")
    if dt_value > h_crit:
        raise StabilityError(
            f"dt={dt_value:.6g} s exceeds the critical time step {h_crit:.6g} s of "
            f"this scene; use dt <= {h_crit:.6g} or dt=None for an automatic step"
        )
    return dt_value, h_crit
