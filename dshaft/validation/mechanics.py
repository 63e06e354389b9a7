"""The core engine's validation cases: the seed's 5.5.4 cases and analytic checks.

Each producer returns ``make_case`` dicts (see ``dshaft.validate``); with ``plots``
it also draws the seed's Figures 5.7 (stack energy), 5.8 (top-ball position against
iterations) and 5.9 (the 100-ball chain's accelerations against time and distance).
"""

from __future__ import annotations

import jax
import numpy as np

import dshaft
from dshaft.validation.case import make_case

STACK = dict(n_balls=9, diameter=1.0, mass=1.5708, kn=4000.0, gravity=9.81)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def stack_cases(fast: bool, plots) -> list[dict]:
    """Energy (Fig. 5.7) and relaxation (Fig. 5.8) of the 9-ball stack."""
    m, g, kn = STACK["mass"], STACK["gravity"], STACK["kn"]
    scene = dshaft.scenes.ball_stack(restitution=1.0, **STACK)
    run = dshaft.run(scene, duration=10.0, receivers={"position": [8]})
    total = np.asarray(run.energy["total"])
    e0 = float(total[0])
    drift = float(np.max(np.abs(total - e0)) / e0)
    cases = [
        make_case("stack_energy_initial", e0, 554.74, "J", 1e-4,
                  note="sum m g z at t = 0"),
        make_case("stack_energy_drift", drift, 0.0, "1", 5e-3, rel_error=drift,
                  note=f"max |E - E0|/E0 over 10 s undamped, dt = {run.dt:.3g} s"),
    ]
    exact_top = 8.0 - 36.0 * m * g / kn
    adaptive = dshaft.relax(scene, method="adaptive", tol=1e-8, track=[8])
    cases.append(make_case("stack_static_top", adaptive.position[8, 2], exact_top, "m",
                           1e-6, note="adaptive DR to residual 1e-8; 8 - 36 m g / kn"))
    # float32 positions put a floor near 1e-5 under the residual of unbonded
    # contacts (overlaps from absolute positions), so float32 compares at 1e-4.
    tol = 1e-6 if jax.config.jax_enable_x64 else 1e-4
    viscous = dshaft.relax(dshaft.scenes.ball_stack(restitution=0.2, **STACK),
                           method="viscous", tol=tol, track=[8])
    adaptive6 = dshaft.relax(scene, method="adaptive", tol=tol, track=[8])
    ratio = viscous.iterations / max(adaptive6.iterations, 1)
    ok = ratio >= 3.0 and viscous.converged and adaptive6.converged
    cases.append(make_case(
        "stack_dr_speedup", ratio, 3.0, "1", 0.0, rel_error=0.0, passed=ok,
        note=f"viscous e=0.2: {viscous.iterations} it, adaptive: "
             f"{adaptive6.iterations} it, both to residual {tol:g}; pass: ratio >= 3"))
    if plots:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for key in ("kinetic", "elastic", "gravitational", "total"):
            ax.plot(run.times, run.energy[key], label=key)
        ax.set(xlabel="time (s)", ylabel="energy (J)", title="Stack energy (seed Fig. 5.7)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(plots / "fig5_7_stack_energy.png", dpi=120)
        n_it = max(viscous.iterations, 1000)
        undamped = dshaft.run(scene, n_steps=n_it, dt=viscous.dt, receivers={"position": [8]})
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(np.arange(len(undamped.times)),
                np.asarray(undamped.receivers["position"])[:, 0, 2], label="undamped (e = 1)")
        ax.plot(np.arange(1, viscous.iterations + 1), viscous.track[:, 0, 2],
                label="viscous DR (e = 0.2)")
        ax.plot(np.arange(1, adaptive6.iterations + 1), adaptive6.track[:, 0, 2],
                label="adaptive DR")
        ax.axhline(exact_top, color="k", lw=0.6, ls="--", label="8 - 36 m g / kn")
        ax.set(xlabel="iteration", ylabel="top ball z (m)",
               title="Dynamic relaxation (seed Fig. 5.8)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(plots / "fig5_8_relaxation.png", dpi=120)
        plt.close("all")
    return cases


stack_cases.case_names = ("stack_energy_initial", "stack_energy_drift",
                          "stack_static_top", "stack_dr_speedup")


def block_cases(fast: bool, plots) -> list[dict]:
    """Adaptive against viscous DR on a gravity-loaded FCC block fixed at its base."""
    cells = (8, 8, 8) if fast else (14, 14, 14)
    common = dict(cells=cells, spacing=0.05, density=2400.0, kn=1e7, gravity=9.81,
                  fixed="bottom")
    adaptive = dshaft.relax(dshaft.scenes.fcc_block(restitution=1.0, **common),
                            method="adaptive", tol=1e-4)
    viscous = dshaft.relax(dshaft.scenes.fcc_block(restitution=0.2, **common),
                           method="viscous", tol=1e-4)
    n = 4 * int(np.prod(cells))
    ratio = viscous.iterations / max(adaptive.iterations, 1)
    ok = ratio >= 10.0 and adaptive.converged and viscous.converged
    return [make_case(
        "block_dr_speedup", ratio, 10.0, "1", 0.0, rel_error=0.0, passed=ok,
        note=f"{n} particles; viscous e=0.2: {viscous.iterations} it, adaptive: "
             f"{adaptive.iterations} it, both to residual 1e-4; pass: ratio >= 10")]


block_cases.case_names = ("block_dr_speedup",)


def chain_exact_velocity(n, kn, mass, v0, times, nodes):
    """Exact semi-discrete velocities of the undamped fixed-free chain.

    M u'' = -K u with ball 0 fixed, the top ball starting at -v0:
    v(t) = sum_k phi_k (phi_k . v(0)) cos(omega_k t), from the eigenvectors of K/m.
    """
    k = np.zeros((n - 1, n - 1))
    idx = np.arange(n - 1)
    k[idx, idx] = 2.0 * kn
    k[-1, -1] = kn
    k[idx[:-1], idx[:-1] + 1] = k[idx[:-1] + 1, idx[:-1]] = -kn
    w2, phi = np.linalg.eigh(k / mass)
    start = np.zeros(n - 1)
    start[-1] = -v0
    coef = phi.T @ start
    full = np.zeros((len(times), n))
    full[:, 1:] = (np.cos(np.outer(times, np.sqrt(w2))) * coef) @ phi.T
    return full[:, nodes]


def chain_l2_error(safety=None, dt=None, duration=4.0, nodes=None):
    """(relative L2 error of receiver velocities, dt, seconds) for the undamped chain."""
    import time

    n, kn, mass = 100, 4000.0, 1.5708
    nodes = list(range(0, n, 3)) if nodes is None else nodes
    scene = dshaft.scenes.ball_chain(n_balls=n, kn=kn, mass=mass, restitution=1.0)
    kwargs = {} if safety is None else {"safety": safety}
    start = time.perf_counter()
    run = dshaft.run(scene, duration=duration, dt=dt, receivers={"velocity": nodes}, **kwargs)
    sim = np.asarray(run.receivers["velocity"])[:, :, 2]
    seconds = time.perf_counter() - start
    exact = chain_exact_velocity(n, kn, mass, 1.0, np.asarray(run.times), nodes)
    return float(np.linalg.norm(sim - exact) / np.linalg.norm(exact)), run.dt, seconds


def chain_cases(fast: bool, plots) -> list[dict]:
    """The 100-ball chain (seed Fig. 5.9): error against the exact discrete response."""
    err, dt, _ = chain_l2_error()
    err2, dt2, _ = chain_l2_error(dt=dt / 2)
    order = float(np.log2(err / err2))
    cases = [
        make_case("chain_wave_error", err, 0.0, "1", 0.15, rel_error=err,
                  note=f"default dt = {dt:.4g} s, 4 s, every 3rd ball; a velocity "
                       "impulse excites every mode, so this is the integrator's "
                       "dispersion at the Nyquist end"),
        make_case("chain_wave_order", order, 2.0, "1", 0.1,
                  note="observed order of the error from dt and dt/2 (velocity Verlet: 2)"),
    ]
    damped = dshaft.scenes.ball_chain(restitution=0.3)
    run = dshaft.run(damped, duration=8.0, receivers={"acceleration": list(range(100))})
    total = np.asarray(run.energy["total"])
    balance = float(np.max(np.abs(total - total[0])) / total[0])
    cases.append(make_case(
        "chain_energy_balance", balance, 0.0, "1", 2e-3, rel_error=balance,
        note="e = 0.3: kinetic + elastic + dissipated, max deviation over 8 s"))
    if plots:
        plt = _plt()
        acc = np.asarray(run.receivers["acceleration"])[:, :, 2]
        t = np.asarray(run.times)
        fig, ax = plt.subplots(figsize=(6, 6))
        for k in range(99, 0, -2):
            # Each trace normalised to its own peak, so that the attenuated arrivals
            # and the reflection from the fixed bottom stay visible.
            trace = acc[:, k] / max(np.max(np.abs(acc[:, k])), 1e-30)
            ax.plot(t, (99 - k) + 1.6 * trace, lw=0.5, color="k")
        ax.set(xlabel="time (s)", ylabel="receiver distance from source (m)",
               title="1-D P-wave in a 100-ball chain, e = 0.3 (seed Fig. 5.9)\n"
                     "acceleration, each trace normalised")
        fig.tight_layout()
        fig.savefig(plots / "fig5_9_chain_wave.png", dpi=120)
        plt.close("all")
    return cases


chain_cases.case_names = ("chain_wave_error", "chain_wave_order", "chain_energy_balance")


def stress_cases(fast: bool, plots) -> list[dict]:
    """Love-Weber stress of a uniformly strained central-spring FCC block: C11."""
    from dshaft.mechanics.stress import average_stress

    d, kn, eps = 0.1, 1e6, 1e-7
    scene = dshaft.scenes.fcc_block(cells=(3, 3, 3), spacing=d, kn=kn, fixed="none")
    state = scene.state._replace(displacement=scene.config.reference @ np.diag([0, 0, eps]))
    volume = scene.config.n_bonds / 6 * d**3 / np.sqrt(2.0)
    sigma = np.asarray(average_stress(scene, state, volume=volume))
    c11 = sigma[2, 2] / eps
    return [make_case("love_weber_c11", c11, 2 * kn / (np.sqrt(2) * d), "Pa", 1e-5,
                      note="uniaxial strain 1e-7, C11 = 2 kn / a")]


stress_cases.case_names = ("love_weber_c11",)


PRODUCERS = [stack_cases, block_cases, chain_cases, stress_cases]
