"""Critical time step of the central-difference scheme for a mechanics scene.

``h_crit = (2 / omega_max) (sqrt(1 + zeta^2) - zeta)`` (Belytschko's bound for
central differences with damping), where ``omega_max^2`` is the largest eigenvalue
of ``M^-1 K`` over translations and rotations and ``zeta`` the damping ratio of that
mode. ``K`` is assembled from every pair that can carry force: bonds with their
(k_n, k_s) and, for unbonded contacts, the pairs within reach with their linear
stiffness or, for Hertz, the tangent stiffness at the largest overlap the initial
kinetic energy can produce. ``omega_max`` comes from Lanczos iteration, checked
against the 1D chain's exact ``h_crit = sqrt(m/k)`` in the tests.
"""

from __future__ import annotations

import numpy as np

from dshaft.errors import StabilityError


def concrete(x):
    """The numeric value of ``x``, looking through autodiff tracers; None under jit."""
    while hasattr(x, "primal"):
        x = x.primal
    try:
        return np.asarray(x, dtype=np.float64)
    except Exception:  # a jit tracer has no value
        return None


def _pairs(config, params, velocity):
    """(i, j, n, kn, ks, c_over_k) for every pair that can carry force."""
    n_b = config.n_bonds
    mass = np.broadcast_to(concrete(params["mass"]), (config.n_particles,))
    rows = []
    if n_b:
        vec = config.bond_vector
        unit = vec / np.linalg.norm(vec, axis=1, keepdims=True)
        kn = np.broadcast_to(concrete(params["kn"]), (n_b,))
        ks = np.broadcast_to(concrete(params["ks"]), (n_b,)) if config.shear else 0 * kn
        rows.append((config.bond_i, config.bond_j, unit, kn, ks))
    if config.contact != "none":
        rows.append(_contact_pairs(config, params, mass, velocity))
    i = np.concatenate([r[0] for r in rows])
    j = np.concatenate([r[1] for r in rows])
    n = np.concatenate([r[2] for r in rows])
    kn = np.concatenate([r[3] for r in rows]).astype(float)
    ks = np.concatenate([np.broadcast_to(r[4], r[3].shape) for r in rows]).astype(float)
    return i, j, n, kn, ks, mass


def _contact_pairs(config, params, mass, velocity):
    ref = config.reference
    radius = config.radius
    diff = ref[None, :, :] - ref[:, None, :]
    dist = np.linalg.norm(diff, axis=-1)
    reach = radius[:, None] + radius[None, :]
    i, j = np.nonzero(np.triu(dist < 1.5 * reach, 1))
    unit = diff[i, j] / dist[i, j, None]
    if config.contact == "linear":
        kn = np.full(len(i), float(concrete(params["kn"])))
        ks = np.full(len(i), float(concrete(params["ks"]))) if config.shear else 0 * kn
        return i, j, unit, kn, ks
    from dshaft.contacts.hertz import effective_moduli

    youngs, poisson = float(concrete(params["youngs"])), float(concrete(params["poisson"]))
    e_star, compliance = effective_moduli(youngs, poisson)
    r_star = radius[i] * radius[j] / (radius[i] + radius[j])
    m_star = mass[i] * mass[j] / (mass[i] + mass[j])
    # Largest overlap: all kinetic energy of the fastest approach into the spring,
    # plus the static overlap under gravity of everything above (a generous bound).
    vel = np.zeros((1, 3)) if velocity is None else np.asarray(concrete(velocity))
    v_max = float(np.max(np.linalg.norm(vel, axis=1), initial=0.0)) * 2.0 + 1e-12
    delta_kin = (15.0 * m_star * v_max**2 / (16.0 * e_star * np.sqrt(r_star))) ** 0.4
    g = float(concrete(params.get("gravity", 0.0))) if config.gravity else 0.0
    weight = mass.sum() * g
    delta_grav = (3.0 * weight / (4.0 * e_star * np.sqrt(r_star))) ** (2.0 / 3.0)
    delta = np.maximum(np.maximum(delta_kin, delta_grav), 1e-6 * r_star)
    a = np.sqrt(r_star * delta)
    kn = 2.0 * e_star * a
    ks = 8.0 * a / compliance if config.shear else 0 * kn
    return i, j, unit, kn, ks


def omega_max(config, params, velocity=None, iterations: int = 80, seed: int = 0):
    """Largest natural frequency (rad/s) by Lanczos iteration on M^-1/2 K M^-1/2.

    ``velocity`` (N, 3), the initial velocities, sizes the Hertz overlap estimate.
    """
    i, j, n, kn, ks, mass = _pairs(config, params, velocity)
    radius = config.radius
    free = ~np.asarray(config.fixed)
    rot = config.rotations
    inert = 0.4 * mass * radius**2
    scale_u = 1.0 / np.sqrt(mass)
    scale_w = 1.0 / np.sqrt(inert) if rot else None
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((config.n_particles, 3)) * free[:, None]
    w = rng.standard_normal((config.n_particles, 3)) * free[:, None] if rot else None

    n_nodes = config.n_particles

    def scatter(index, values):
        # Sum rows of ``values`` into their nodes (np.add.at is ~50x slower).
        return np.stack(
            [np.bincount(index, weights=values[:, k], minlength=n_nodes) for k in range(3)],
            axis=1,
        )

    def apply(u, w):
        du = u * scale_u[:, None]
        delta = du[j] - du[i]
        if rot:
            dw = w * scale_w[:, None]
            delta = delta - np.cross(dw[j], radius[j, None] * n) - np.cross(
                dw[i], radius[i, None] * n
            )
        dn = np.sum(delta * n, 1, keepdims=True)
        f = kn[:, None] * dn * n + ks[:, None] * (delta - dn * n)  # force on i
        out_u = (scatter(j, f) - scatter(i, f)) * scale_u[:, None] * free[:, None]
        out_w = None
        if rot:
            ft = ks[:, None] * (delta - dn * n)
            out_w = -(
                scatter(i, np.cross(radius[i, None] * n, ft))
                + scatter(j, np.cross(radius[j, None] * n, ft))
            )
            out_w = out_w * scale_w[:, None] * free[:, None]
        return out_u, out_w

    # Lanczos on the symmetric operator: its largest Ritz value converges to
    # lambda_max in a few dozen products where plain power iteration needs
    # hundreds (the top of a lattice's spectrum is dense).
    size = u.size

    def flat_apply(x):
        xu = x[:size].reshape(u.shape)
        xw = x[size:].reshape(u.shape) if rot else None
        ku, kw = apply(xu, xw)
        return np.concatenate([ku.ravel(), kw.ravel()]) if rot else ku.ravel()

    q = np.concatenate([u.ravel(), w.ravel()]) if rot else u.ravel()
    norm = np.linalg.norm(q)
    if norm == 0:
        return 0.0
    q = q / norm
    q_prev = np.zeros_like(q)
    alphas, betas = [], []
    beta = 0.0
    lam = 0.0
    for k in range(iterations):
        z = flat_apply(q) - beta * q_prev
        alpha = float(q @ z)
        z -= alpha * q
        alphas.append(alpha)
        beta = float(np.linalg.norm(z))
        ritz = np.linalg.eigvalsh(
            np.diag(alphas) + np.diag(betas, 1) + np.diag(betas, -1)
        )[-1]
        if beta <= 1e-12 * abs(alpha) or (k > 5 and abs(ritz - lam) <= 1e-7 * ritz):
            lam = ritz
            break
        lam = ritz
        betas.append(beta)
        q_prev, q = q, z / beta
    return float(np.sqrt(max(lam, 0.0)) * 1.02)


def modal_damping_ratio(config, params, omega, velocity=None) -> float:
    """Damping ratio of the fastest mode, stiffness-proportional approximation."""
    zeta = float(np.max(concrete(params.get("damping", 0.0))))
    if zeta == 0.0 or omega == 0.0:
        return 0.0
    i, j, n, kn, ks, mass = _pairs(config, params, velocity)
    m_star = mass[i] * mass[j] / (mass[i] + mass[j])
    c_over_k = 2.0 * zeta * np.sqrt(m_star / np.maximum(kn, 1e-300))
    return float(np.max(c_over_k) * omega / 2.0)


_CACHE: dict = {}


def _key(config, params, velocity):
    parts = [hash(config)]
    for name in ("mass", "kn", "ks", "damping", "youngs", "poisson", "gravity"):
        if name in params:
            parts.append(np.asarray(concrete(params[name])).tobytes())
    if config.contact == "hertz" and velocity is not None:
        parts.append(np.asarray(concrete(velocity)).tobytes())
    return tuple(parts)


def critical_time_step(config, params, velocity=None) -> float:
    """h_crit of the central-difference scheme for this scene, seconds.

    Cached per scene layout and parameter values (the estimate costs a few hundred
    sparse products)."""
    key = _key(config, params, velocity)
    if key in _CACHE:
        return _CACHE[key]
    if len(_CACHE) > 256:
        _CACHE.clear()
    _CACHE[key] = _critical_time_step(config, params, velocity)
    return _CACHE[key]


def _critical_time_step(config, params, velocity) -> float:
    omega = omega_max(config, params, velocity)
    if omega == 0.0:
        return float("inf")
    zeta = modal_damping_ratio(config, params, omega, velocity)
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
