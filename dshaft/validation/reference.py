"""Analytic reference solutions: one copy, used by ``dshaft validate`` and the bench.

Everything here is plain NumPy/``math`` on host floats, computed independently of
the simulator (closed forms, eigen-decompositions, series, quadrature); nothing is
copied from a previous run. SI units throughout, temperatures in degrees C.

Mechanics
  * ``chain_velocity`` / ``chain_displacement``: the undamped fixed-free chain of
    ``n`` equal balls joined by springs ``kn``, ball 0 fixed, the top ball given
    velocity ``-v0`` at t = 0 (seed Fig. 5.9). Modal solution of ``M u'' = -K u``.
  * ``stack_static_top``: static height of the top ball of a stack on a fixed ball.
  * ``fcc_c11``: ``C11 = 2 kn / a`` of a central-spring FCC lattice (a = sqrt(2) d).
  * ``p_wave_speed_100``: ``c_p = d sqrt((kn + ks)/m)`` along [100] (PHYSICS.md 2).

Contacts (two equal spheres, head on)
  * ``hertz_contact_time``: ``t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)`` (Johnson 1985).
  * ``linear_contact_time``: ``t_c = pi / sqrt(k/m* - (C/(2 m*))^2)`` (seed eq. 5.28).

Rods (sonic echo, PHYSICS.md section 4)
  * ``rod_head_velocity``: head velocity of a free-headed rod of piecewise-constant
    impedance under a half-sine hammer force, by d'Alembert wave trains.

Thermal (PHYSICS.md section 3)
  * ``slab_temperature``: slab with faces held at 0 and uniform generation (Fourier).
  * ``semi_infinite_temperature``: ``T_s + (T_i - T_s) erf(x / (2 sqrt(alpha t)))``.
  * ``sine_decay_rate``: decay rate ``alpha |k|^2`` of a sinusoidal field.
  * ``adiabatic_rise`` and ``adiabatic_time_at_age``: adiabatic curing (Schindler &
    Folliard 2005 hydration with the Arrhenius equivalent age).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from dshaft.thermal.hydration import GAS_CONSTANT, KELVIN

HOUR = 3600.0


# --- mechanics -------------------------------------------------------------------


def _chain_modes(n: int, kn: float, mass: float, v0: float):
    """(omega (n-1,) rad/s, eigenvectors (n-1, n-1), modal amplitudes of v(0) (n-1,))
    of the fixed-free chain's ``K/m`` over the free balls 1..n-1.

    ``K`` is tridiagonal: ``2 kn`` on the diagonal except ``kn`` for the free top
    ball, ``-kn`` beside it; the top ball starts at velocity ``-v0``.
    """
    k = np.zeros((n - 1, n - 1))
    idx = np.arange(n - 1)
    k[idx, idx] = 2.0 * kn
    k[-1, -1] = kn
    k[idx[:-1], idx[:-1] + 1] = k[idx[:-1] + 1, idx[:-1]] = -kn
    w2, phi = np.linalg.eigh(k / mass)
    start = np.zeros(n - 1)
    start[-1] = -v0
    return np.sqrt(w2), phi, phi.T @ start


def chain_velocity(n: int, kn: float, mass: float, v0: float,
                   times: Sequence[float], nodes: Sequence[int]) -> np.ndarray:
    """Exact semi-discrete velocities (m/s) of the undamped fixed-free chain.

    ``n`` balls of ``mass`` kg joined by springs ``kn`` N/m, ball 0 fixed, the top
    ball (n - 1) starting at ``-v0`` m/s, all at rest length:
    ``v(t) = sum_k phi_k (phi_k . v(0)) cos(omega_k t)``, eigenpairs of ``K/m``.
    Returns shape ``(len(times), len(nodes))``; ``nodes`` index all n balls (ball 0
    has velocity 0).
    """
    omega, phi, coef = _chain_modes(n, kn, mass, v0)
    full = np.zeros((len(times), n))
    full[:, 1:] = (np.cos(np.outer(times, omega)) * coef) @ phi.T
    return full[:, nodes]


def chain_displacement(n: int, kn: float, mass: float, v0: float,
                       times: Sequence[float], nodes: Sequence[int]) -> np.ndarray:
    """Exact displacements (m) of the chain of ``chain_velocity``:
    ``u(t) = sum_k phi_k (phi_k . v(0)) sin(omega_k t) / omega_k``.

    Shape ``(len(times), len(nodes))``; ball 0 stays at 0.
    """
    omega, phi, coef = _chain_modes(n, kn, mass, v0)
    full = np.zeros((len(times), n))
    full[:, 1:] = (np.sin(np.outer(times, omega)) / omega * coef) @ phi.T
    return full[:, nodes]


def stack_static_top(n_balls: int, diameter: float, mass: float, kn: float,
                     gravity: float) -> float:
    """Static centre height (m) of the top ball of a stack on a fixed bottom ball.

    Linear contacts: the contact below ball a carries ``(n - a) m g``, so the top
    sits at ``(n - 1) d - n (n - 1)/2 m g / kn`` (9 balls: ``8 d - 36 m g / kn``).
    """
    n = n_balls
    return (n - 1) * diameter - n * (n - 1) / 2 * mass * gravity / kn


def fcc_c11(kn: float, spacing: float) -> float:
    """``C11 = 2 kn / a`` (Pa) of a central-spring FCC lattice, cubic edge
    ``a = sqrt(2) d`` for nearest-neighbour distance ``d`` = ``spacing`` m."""
    return 2 * kn / (np.sqrt(2) * spacing)


def fcc_youngs_100(kn: float, spacing: float) -> float:
    """Young's modulus (Pa) along [100] of the central-spring FCC lattice:
    ``(C11 - C12)(C11 + 2 C12)/(C11 + C12) = 4 kn/(3 a)`` with ``C11 = 2 kn/a``,
    ``C12 = kn/a`` (PHYSICS.md section 2); its Poisson ratio is
    ``C12/(C11 + C12) = 1/3``."""
    return 4 * kn / (3 * np.sqrt(2) * spacing)


def fcc_restrained_thermal_stress(kn: float, spacing: float, expansion: float,
                                  temperature_change: float, restraint: str) -> float:
    """Compressive stress (Pa, positive for heating) of the central-spring FCC
    lattice heated by ``temperature_change`` K with expansion coefficient
    ``expansion`` 1/K and held: ``restraint="uniaxial"`` (along [100] only, the
    sides free) ``E alpha dT``; ``"full"`` (every direction) ``E alpha dT/(1 - 2
    nu) = (C11 + 2 C12) alpha dT = 4 kn alpha dT/a``."""
    youngs, nu = fcc_youngs_100(kn, spacing), 1.0 / 3.0
    factor = {"uniaxial": 1.0, "full": 1.0 / (1.0 - 2.0 * nu)}[restraint]
    return youngs * factor * expansion * temperature_change


def bar_head_stiffness(axial_rigidity: float, length: float) -> float:
    """Head stiffness (N/m) of an elastic bar of axial rigidity ``E A`` (N) and
    ``length`` (m) on a rigid base, without shaft resistance: ``E A / L``."""
    return axial_rigidity / length


def winkler_head_stiffness(axial_rigidity: float, length: float, shaft_spring: float,
                           toe_spring: float) -> float:
    """Head stiffness (N/m) of an elastic bar (``E A``, N; ``length``, m) on
    distributed springs ``k_s`` (N/m per m of shaft) with a toe spring ``K_b``
    (N/m): ``E A w'' = k_s w``, ``E A w'(toe) = K_b w(toe)``, so with
    ``lambda = sqrt(k_s / E A)`` and ``t = tanh(lambda L)``,
    ``K = E A lambda (K_b + E A lambda t) / (E A lambda + K_b t)``, exact for a
    uniform rod (the form of Randolph & Wroth 1978, J. Geotech. Eng. Div.
    104(GT12), for a compressible pile with their shaft and base springs;
    ``K_b -> inf`` gives ``E A lambda coth(lambda L)``, ``k_s -> 0`` the bar and
    toe in series)."""
    ea_lambda = math.sqrt(shaft_spring * axial_rigidity)
    t = math.tanh(math.sqrt(shaft_spring / axial_rigidity) * length)
    return ea_lambda * (toe_spring + ea_lambda * t) / (ea_lambda + toe_spring * t)


def cylinder_thermal_stress(r, radius: float, modulus: float, rise: float):
    """(hoop, radial) stress (Pa, tension positive) at ``r`` (m) in a long solid
    cylinder of ``radius`` (m) in plane strain, free at its surface, with the
    parabolic temperature ``T = T0 + dT (1 - r^2 / R^2)`` (``rise`` = dT, K; the
    stress-free temperature T0).

    From the displacement solution of ``(lambda + 2 mu) d/dr[(1/r) d(r u)/dr]
    = beta dT/dr`` with ``sigma_r(R) = 0`` (Timoshenko & Goodier, Theory of
    Elasticity, 3rd ed., sec. 150): ``sigma_theta = M [I(R)/R^2 + I(r)/r^2 - T]``,
    ``sigma_r = M [I(R)/R^2 - I(r)/r^2]``, ``I(r) = int_0^r T r' dr'``,
    ``M = 2 mu beta / (lambda + 2 mu)`` (``modulus``, Pa/K; ``alpha E/(1 - nu)``
    for an isotropic solid). For the parabola ``I(r)/r^2 = dT (1/2 - r^2/(4 R^2))``:
    ``sigma_theta = M dT (3 r^2/R^2 - 1)/4``, ``sigma_r = M dT (r^2/R^2 - 1)/4``, so
    ``sigma_theta(R) = M dT/2`` (tension) and ``sigma_theta(0) = sigma_r(0) =
    -M dT/4``."""
    s = (np.asarray(r, float) / radius) ** 2
    return modulus * rise * (3.0 * s - 1.0) / 4.0, modulus * rise * (s - 1.0) / 4.0


def p_wave_speed_100(spacing: float, kn: float, mass: float, ks: float = 0.0) -> float:
    """Long-wave P speed (m/s) along [100] of the FCC lattice:
    ``c_p = d sqrt((kn + ks) / m)`` (PHYSICS.md section 2)."""
    return spacing * math.sqrt((kn + ks) / mass)


# --- contacts --------------------------------------------------------------------


def hertz_contact_time(radius: float, density: float, velocity: float,
                       youngs: float, poisson: float) -> float:
    """Duration (s) of an elastic head-on Hertz collision of two equal spheres.

    ``t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)`` with ``m* = m/2``, ``R* = R/2``,
    ``E* = E / (2 (1 - nu^2))`` and ``v`` the relative impact speed (m/s);
    2.868 = 2 x 1.4716 x (15/16)^(2/5) rounded to four figures (Johnson 1985,
    eq. 11.24 with the Hertz force law). ``radius`` m, ``density`` kg/m^3,
    ``youngs`` Pa.
    """
    mass = density * 4.0 / 3.0 * np.pi * radius**3
    m_star, r_star = 0.5 * mass, 0.5 * radius
    e_star = youngs / (2.0 * (1.0 - poisson**2))
    return 2.868 * (m_star**2 / (r_star * e_star**2 * velocity)) ** 0.2


def linear_contact_time(kn: float, mass: float, damping_ratio: float) -> float:
    """Duration (s) of a linear spring-dashpot contact of two equal spheres.

    ``t_c = pi / sqrt(k/m* - (C/(2 m*))^2)``, ``m* = m/2``,
    ``C = 2 zeta sqrt(m* k)`` (seed eq. 5.28); ``kn`` N/m, ``mass`` kg of one
    sphere, ``damping_ratio`` zeta (0 gives ``pi sqrt(m*/k)``).
    """
    m_star = 0.5 * mass
    c = 2.0 * damping_ratio * np.sqrt(m_star * kn)
    return float(np.pi / np.sqrt(kn / m_star - (c / (2.0 * m_star)) ** 2))


# --- rods ------------------------------------------------------------------------


def half_sine(t, pulse_width: float, peak_force: float) -> np.ndarray:
    """``peak_force sin(pi t / T)`` for ``0 <= t <= T = pulse_width``, else 0 (N)."""
    t = np.asarray(t, float)
    inside = (t >= 0.0) & (t <= pulse_width)
    return np.where(inside, peak_force * np.sin(np.pi * t / pulse_width), 0.0)


def rod_head_velocity(times: Sequence[float], sections: Sequence[tuple],
                      pulse_width: float, peak_force: float,
                      toe_impedance: float = 0.0, floor: float = 1e-13) -> np.ndarray:
    """Exact head velocity (m/s, z up) of a 1-D rod hit by a half-sine hammer.

    ``sections``: ``(length m, impedance Z = E A / c N s/m, wave speed c m/s)`` from
    the head down, each uniform, joined by sharp steps; the force ``F(t) =
    peak_force sin(pi t / T)`` pushes the free head down; the toe is free
    (``toe_impedance`` 0) or a dashpot of that impedance (N s/m).

    d'Alembert in each section: the down-going velocity ``a(t - z/c)`` and up-going
    ``b(t + z/c)`` (positive down) carry compressive forces ``Z a`` and ``-Z b``.
    Continuity of velocity and force at a step ``Z_1 -> Z_2`` reflects a down-going
    wave by ``(Z_1 - Z_2)/(Z_1 + Z_2)`` and transmits ``2 Z_1/(Z_1 + Z_2)``
    (up-going: ``(Z_2 - Z_1)/(Z_1 + Z_2)`` and ``2 Z_2/(Z_1 + Z_2)``); the toe
    reflects ``(Z - Z_toe)/(Z + Z_toe)``; at the head ``Z_0 (a - b) = F`` sends the
    up-going wave back unchanged. Every wave is the input pulse delayed and scaled,
    so the head velocity is ``v = -(F(t) + 2 sum_k b_k F(t - tau_k)) / Z_0`` over the
    up-going trains (amplitude ``b_k``, arrival ``tau_k``) that reach it before the
    last time; trains arriving together are summed, those below ``floor`` dropped.
    Returns ``(len(times),)``.
    """
    times = np.asarray(times, float)
    t_end = float(times.max()) if times.size else 0.0
    z = [float(s[1]) for s in sections]
    travel = [s[0] / s[2] for s in sections]
    last = len(sections) - 1
    pending: dict = {}  # (rounded time, section, down) -> [time, amplitude]
    queue: list = []

    def push(t, k, down, amp):
        if abs(amp) < floor or t > t_end:
            return
        key = (round(t / max(t_end, 1e-300), 9), k, down)
        if key in pending:
            pending[key][1] += amp
        else:
            pending[key] = [t, amp]
            heapq.heappush(queue, key)

    arrivals = []
    push(0.0, 0, True, 1.0)
    while queue:
        key = heapq.heappop(queue)
        t, amp = pending.pop(key)
        _, k, down = key
        t = t + travel[k]
        if down and k == last:
            push(t, k, False, amp * (z[k] - toe_impedance) / (z[k] + toe_impedance))
        elif down:
            z1, z2 = z[k], z[k + 1]
            push(t, k, False, amp * (z1 - z2) / (z1 + z2))
            push(t, k + 1, True, amp * 2.0 * z1 / (z1 + z2))
        elif k == 0:
            arrivals.append((t, amp))
            push(t, 0, True, amp)
        else:
            z1, z2 = z[k - 1], z[k]
            push(t, k - 1, False, amp * 2.0 * z2 / (z1 + z2))
            push(t, k, True, amp * (z2 - z1) / (z1 + z2))
    total = half_sine(times, pulse_width, peak_force)
    for tau, amp in arrivals:
        total = total + 2.0 * amp * half_sine(times - tau, pulse_width, peak_force)
    return -total / z[0]


# --- thermal ---------------------------------------------------------------------


def slab_temperature(x: float, t: float, length: float = 2.0, k: float = 2.0,
                     rho_c: float = 2.4e6, q: float = 1000.0,
                     terms: int = 400) -> float:
    """Temperature rise (K) at depth ``x`` m and time ``t`` s of a slab of thickness
    ``length`` m, faces held at 0, uniform generation ``q`` W/m^3 from t = 0.

    ``T = q x (L - x) / (2 k) - sum_{n odd} 4 q L^2 / (k (n pi)^3)
    sin(n pi x / L) exp(-(n pi / L)^2 alpha t)``, ``alpha = k / (rho c)``;
    ``k`` W/(m K), ``rho_c`` J/(m^3 K), the first ``terms`` odd terms.
    """
    alpha = k / rho_c
    n = np.arange(1, 2 * terms, 2)
    series = (4 * q * length**2 / (k * (n * np.pi) ** 3)
              * np.sin(n * np.pi * x / length)
              * np.exp(-((n * np.pi / length) ** 2) * alpha * t))
    return q * x * (length - x) / (2 * k) - series.sum()


def semi_infinite_temperature(x: float, t: float, alpha: float, surface: float,
                              initial: float) -> float:
    """Temperature (C) at depth ``x`` m after ``t`` s in a half-space at ``initial``
    whose face is held at ``surface`` from t = 0:
    ``T_s + (T_i - T_s) erf(x / (2 sqrt(alpha t)))``, diffusivity ``alpha`` m^2/s."""
    return surface + (initial - surface) * math.erf(x / (2 * math.sqrt(alpha * t)))


def sine_decay_rate(k: float, rho_c: float, wave: np.ndarray) -> float:
    """Decay rate (1/s) ``alpha |k|^2`` of a field ``sin(k . x)``, wave vector
    ``wave`` (3,) rad/m, conductivity ``k`` W/(m K), ``rho_c`` J/(m^3 K)."""
    return k / rho_c * float(wave @ wave)


def adiabatic_rise(heat: float, binder: float, alpha_u: float,
                   heat_capacity: float) -> float:
    """Final adiabatic temperature rise (K): ``H_u C_c alpha_u / (rho c)``, with
    ``heat`` H_u J/kg, ``binder`` C_c kg/m^3, ``heat_capacity`` rho c J/(m^3 K)."""
    return heat * binder * alpha_u / heat_capacity


def adiabatic_time_at_age(te_target: float = 24 * HOUR, t0: float = 20.0,
                          rise: float = 57.5, tau: float = 15 * HOUR,
                          beta: float = 0.75, energy: float = 40e3,
                          t_ref: float = 20.0) -> tuple[float, float]:
    """(t s, T C) when the equivalent age reaches ``te_target`` s in adiabatic curing.

    Adiabatic, T is a function of the equivalent age alone:
    ``T(t_e) = T_0 + dT_max exp(-(tau/t_e)^beta)``, so
    ``t = int_0^{t_e} exp(-(E/R)(1/T_r - 1/T(s))) ds`` (T in kelvin, ``energy`` E
    J/mol, ``tau`` s).
    """
    def temperature(te):
        return t0 + rise * math.exp(-((tau / te) ** beta)) if te > 0 else t0

    def dt_dte(te):
        t_k = temperature(te) + KELVIN
        return math.exp(-energy / GAS_CONSTANT * (1 / (t_ref + KELVIN) - 1 / t_k))

    # Composite 16-point Gauss-Legendre over 400 panels: the integrand is smooth
    # (it starts at 1 and rises with the temperature), so this is exact to ~1e-12.
    nodes, weights = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0.0, te_target, 401)
    t = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        x = 0.5 * (b - a) * nodes + 0.5 * (a + b)
        t += 0.5 * (b - a) * sum(w * dt_dte(xi) for w, xi in zip(weights, x))
    return t, temperature(te_target)


def bessel_j(order: int, x) -> np.ndarray:
    """Bessel function of the first kind ``J_n(x)`` (integer ``order`` n, real x),
    from Bessel's integral ``J_n(x) = (1/pi) int_0^pi cos(n tau - x sin tau) dtau``
    by the midpoint rule over the whole period (the integrand is smooth, periodic
    and even, so the rule converges geometrically: 1e-15 with ``|x| + 40`` points)."""
    x = np.asarray(x, float)
    points = 40 + int(np.ceil(np.abs(x).max(initial=0.0)))
    tau = np.pi * (np.arange(2 * points) + 0.5) / points  # midpoints over [0, 2 pi)
    return np.cos(order * tau - x[..., None] * np.sin(tau)).mean(-1)


def _bisect(fn, lo: float, hi: float, iterations: int = 100) -> float:
    """A root of ``fn`` in [lo, hi], where it changes sign, by bisection."""
    f_lo = fn(lo)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        f_mid = fn(mid)
        if (f_mid < 0) == (f_lo < 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def cylinder_eigenvalues(biot: float, count: int) -> np.ndarray:
    """The first ``count`` positive roots of ``zeta J1(zeta) = Bi J0(zeta)``
    (Incropera eq. 5.50c), Bi = h R / k > 0.

    The n-th root lies between the (n-1)-th zero of J1 (0 for n = 1) and the n-th
    zero of J0 (at most one root there, the zeros of J0 and J1 interlacing, about pi
    apart), so a scan of ``f = zeta J1 - Bi J0`` at spacing pi/32 brackets each sign
    change and bisection refines it.
    """
    def f(z):
        return float(z * bessel_j(1, z) - biot * bessel_j(0, z))

    grid = np.arange(0, 32 * (count + 2)) * (np.pi / 32)
    grid[0] = 1e-12 * min(1.0, biot)  # f(0+) = -Bi < 0
    values = grid * bessel_j(1, grid) - biot * bessel_j(0, grid)
    starts = np.flatnonzero(np.signbit(values[:-1]) != np.signbit(values[1:]))
    roots = [_bisect(f, grid[s], grid[s + 1]) for s in starts[:count]]
    return np.asarray(roots)


def cylinder_cooling(r_over_r: float, fourier: float, biot: float,
                     terms: int = 60) -> float:
    """``theta / theta_i`` in a long cylinder, initially uniform, cooling by
    convection (Biot number ``biot`` = h R/k) at its side, at radius
    ``r_over_r`` = r/R and Fourier number ``fourier`` = alpha t / R^2:
    ``sum_n C_n exp(-zeta_n^2 Fo) J0(zeta_n r/R)``,
    ``C_n = 2 J1(zeta_n) / (zeta_n (J0^2(zeta_n) + J1^2(zeta_n)))`` (Incropera,
    Fundamentals of Heat and Mass Transfer, eq. 5.49-5.50), ``theta = T - T_inf``.
    """
    zeta = cylinder_eigenvalues(biot, terms)
    j0, j1 = bessel_j(0, zeta), bessel_j(1, zeta)
    c = 2.0 * j1 / (zeta * (j0**2 + j1**2))
    return float(np.sum(c * np.exp(-zeta**2 * fourier) * bessel_j(0, zeta * r_over_r)))


def cylinder_generation(r: float, t: float, radius: float, k: float, rho_c: float,
                        q: float, h: float, terms: int = 60) -> float:
    """Rise above the ambient (K) at radius ``r`` m and time ``t`` s of a long
    cylinder of ``radius`` m that starts at the ambient temperature and generates
    ``q`` W/m^3 from t = 0, with convection ``h`` W/(m^2 K) at its side
    (``k`` W/(m K), ``rho_c`` J/(m^3 K)).

    ``theta = theta_s(r) - sum_n a_n exp(-zeta_n^2 alpha t/R^2) J0(zeta_n r/R)``
    with the steady rise ``theta_s = q (R^2 - r^2)/(4 k) + q R/(2 h)``, the roots
    ``zeta_n`` of ``cylinder_eigenvalues(h R/k)`` and ``a_n`` the projection of
    ``theta_s`` on ``J0(zeta_n r/R)`` (weight r): with ``theta_s = A - B r^2``,
    ``int_0^R J0(l r) r dr = R J1/l``, ``int_0^R J0(l r) r^3 dr = R^3 J1/l - 2 R^2
    J2/l^2`` (``J2 = 2 J1/x - J0``) and the norm ``(R^2/2)(J0^2 + J1^2)``, all at
    ``x = l R = zeta_n``.
    """
    zeta = cylinder_eigenvalues(h * radius / k, terms)
    j0, j1 = bessel_j(0, zeta), bessel_j(1, zeta)
    j2 = 2.0 * j1 / zeta - j0
    lam = zeta / radius
    big_a = q * radius**2 / (4 * k) + q * radius / (2 * h)
    big_b = q / (4 * k)
    proj = (big_a * radius * j1 / lam
            - big_b * (radius**3 * j1 / lam - 2 * radius**2 * j2 / lam**2))
    a = proj / (0.5 * radius**2 * (j0**2 + j1**2))
    steady = big_a - big_b * r**2
    decay = np.exp(-zeta**2 * (k / rho_c) * t / radius**2)
    return float(steady - np.sum(a * decay * bessel_j(0, lam * r)))
