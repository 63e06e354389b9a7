"""The core engine's validation cases: the seed's 5.5.4 cases and analytic checks.

Each producer ``fn(fast, plots, dtype)`` returns ``Case`` records (see
``dshaft.validation.case``); references come from ``dshaft.validation.reference``.
With ``plots`` it also draws the seed's Figures 5.7 (stack energy), 5.8 (top-ball
position against iterations) and 5.9 (the 100-ball chain's accelerations against
time and distance).

* ``stack_*``: the 9-ball stack of linear contacts on a fixed ball: energy at t = 0
  (``sum m g z``), energy drift of the undamped run, static top height
  ``8 - 36 m g / kn`` by adaptive dynamic relaxation, and its speed-up on viscous
  relaxation.
* ``block_dr_speedup``: the same speed-up on a gravity-loaded FCC block.
* ``chain_*``: the undamped 100-ball chain against its exact modal solution (error
  and observed order of velocity Verlet), and the energy balance of the damped one.
* ``love_weber_c11``: Love-Weber stress of a uniformly strained block, ``C11 = 2 kn/a``.
* ``thermal_stress_*``: thermal strain in the bonds' rest lengths (``expansion``,
  ``temperature_change``). ``thermal_stress_restrained``: a bar held along its axis
  (periodic along z: its ends cannot move apart; its sides are free) heated by dT,
  relaxed: axial stress against ``E alpha dT`` (``E = 4 kn/(3 a)`` along [100]), up
  to the free surfaces' share, O(1/n^2) for n x n cells;
  ``thermal_stress_restrained_block``: held in every direction (periodic on every
  axis): ``E alpha dT/(1 - 2 nu) = 4 kn alpha dT/a``, exact.
  ``thermal_stress_free``: a free block heated uniformly, relaxed: max |stress| /
  (E alpha dT), no bond broken although the cut-off ``eps_max`` is half a bond's
  thermal lengthening; ``thermal_stress_free_expansion``: its growth against
  ``alpha dT`` along x, y and z.

Cases whose figure is a maximum or an error over a whole record run with
``sample_every=1`` (every step recorded).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft._util import cast
from dshaft.mechanics.simulator import expected_path
from dshaft.mechanics.stress import average_stress
from dshaft.validation import plots as draw
from dshaft.validation import reference
from dshaft.validation.case import Case, Producer, is_double, make_case

STACK = dict(n_balls=9, diameter=1.0, mass=1.5708, kn=4000.0, gravity=9.81)


def _stack_relaxation(scene, dtype):
    """(case, viscous, adaptive) of the DR speed-up at the precision's tolerance;
    both relaxations track the top ball for Fig. 5.8."""
    # float32 positions put a floor near 1e-5 under the residual of unbonded
    # contacts (overlaps from absolute positions), so float32 compares at 1e-4.
    tol = 1e-6 if is_double(dtype) else 1e-4
    viscous = dshaft.relax(dshaft.scenes.ball_stack(restitution=0.2, **STACK),
                           method="viscous", tol=tol, track=[8], dtype=dtype)
    adaptive = dshaft.relax(scene, method="adaptive", tol=tol, track=[8], dtype=dtype)
    ratio = viscous.iterations / max(adaptive.iterations, 1)
    ok = ratio >= 3.0 and viscous.converged and adaptive.converged
    case = make_case(
        "stack_dr_speedup", ratio, 3.0, "1", 0.0, rel_error=0.0, passed=ok,
        note=f"viscous e=0.2: {viscous.iterations} it, adaptive: "
             f"{adaptive.iterations} it, both to residual {tol:g}; pass: ratio >= 3")
    return case, viscous, adaptive


def stack_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Energy (Fig. 5.7) and relaxation (Fig. 5.8) of the 9-ball stack."""
    scene = dshaft.scenes.ball_stack(restitution=1.0, **STACK)
    run = dshaft.run(scene, duration=10.0, receivers={"position": [8]},
                     sample_every=1, dtype=dtype)
    total = np.asarray(run.energy["total"])
    e0 = float(total[0])
    drift = float(np.max(np.abs(total - e0)) / e0)
    exact_top = reference.stack_static_top(**STACK)
    adaptive = dshaft.relax(scene, method="adaptive", tol=1e-8, track=[8],
                            dtype=dtype)
    speedup, viscous, adaptive6 = _stack_relaxation(scene, dtype)
    cases = [
        make_case("stack_energy_initial", e0, 554.74, "J", 1e-4,
                  note="sum m g z at t = 0"),
        make_case("stack_energy_drift", drift, 0.0, "1", 5e-3, rel_error=drift,
                  note=f"max |E - E0|/E0 over 10 s undamped, dt = {run.dt:.3g} s"),
        make_case("stack_static_top", adaptive.position[8, 2], exact_top, "m",
                  1e-6, note="adaptive DR to residual 1e-8; 8 - 36 m g / kn"),
        speedup,
    ]
    if plots:
        draw.stack_energy(plots / "fig5_7_stack_energy.png", run.times, run.energy)
        n_it = max(viscous.iterations, 1000)
        undamped = dshaft.run(scene, n_steps=n_it, dt=viscous.dt, sample_every=1,
                              receivers={"position": [8]}, dtype=dtype)
        draw.relaxation(plots / "fig5_8_relaxation.png", [
            (np.arange(len(undamped.times)),
             np.asarray(undamped.receivers["position"])[:, 0, 2], "undamped (e = 1)"),
            (np.arange(1, viscous.iterations + 1), viscous.track[:, 0, 2],
             "viscous DR (e = 0.2)"),
            (np.arange(1, adaptive6.iterations + 1), adaptive6.track[:, 0, 2],
             "adaptive DR"),
        ], exact_top)
    return cases


def block_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Adaptive against viscous DR on a gravity-loaded FCC block fixed at its base."""
    cells = (8, 8, 8) if fast else (14, 14, 14)
    common = dict(cells=cells, spacing=0.05, density=2400.0, kn=1e7, gravity=9.81,
                  fixed="bottom")
    adaptive = dshaft.relax(dshaft.scenes.fcc_block(restitution=1.0, **common),
                            method="adaptive", tol=1e-4, dtype=dtype)
    viscous = dshaft.relax(dshaft.scenes.fcc_block(restitution=0.2, **common),
                           method="viscous", tol=1e-4, dtype=dtype)
    n = 4 * int(np.prod(cells))
    ratio = viscous.iterations / max(adaptive.iterations, 1)
    ok = ratio >= 10.0 and adaptive.converged and viscous.converged
    return [make_case(
        "block_dr_speedup", ratio, 10.0, "1", 0.0, rel_error=0.0, passed=ok,
        note=f"{n} particles; viscous e=0.2: {viscous.iterations} it, adaptive: "
             f"{adaptive.iterations} it, both to residual 1e-4; pass: ratio >= 10")]


def chain_l2_error(safety=None, dt=None, duration: float = 4.0, nodes=None, *,
                   dtype) -> tuple[float, float, float]:
    """(relative L2 error of receiver velocities, dt s, seconds) for the undamped
    100-ball chain, every step recorded, against ``reference.chain_velocity``.

    ``safety`` (fraction of the critical step) or ``dt`` (s) set the step (default:
    ``dshaft.run``'s); ``nodes`` the receivers (default every third ball).
    """
    n, kn, mass = 100, 4000.0, 1.5708
    nodes = list(range(0, n, 3)) if nodes is None else nodes
    scene = dshaft.scenes.ball_chain(n_balls=n, kn=kn, mass=mass, restitution=1.0)
    kwargs = {} if safety is None else {"safety": safety}
    start = time.perf_counter()
    run = dshaft.run(scene, duration=duration, dt=dt, receivers={"velocity": nodes},
                     sample_every=1, dtype=dtype, **kwargs)
    sim = np.asarray(run.receivers["velocity"])[:, :, 2]
    seconds = time.perf_counter() - start
    exact = reference.chain_velocity(n, kn, mass, 1.0, np.asarray(run.times), nodes)
    return float(np.linalg.norm(sim - exact) / np.linalg.norm(exact)), run.dt, seconds


def chain_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The 100-ball chain (seed Fig. 5.9): error against the exact discrete response."""
    err, dt, _ = chain_l2_error(dtype=dtype)
    err2, dt2, _ = chain_l2_error(dt=dt / 2, dtype=dtype)
    order = float(np.log2(err / err2))
    cases = [
        make_case("chain_wave_error", err, 0.0, "1", 0.15, rel_error=err,
                  note=f"default dt = {dt:.4g} s, 4 s, every 3rd ball; a velocity "
                       "impulse excites every mode, so this is the integrator's "
                       "dispersion at the Nyquist end"),
        make_case("chain_wave_order", order, 2.0, "1", 0.1,
                  note="observed order of the error from dt and dt/2 "
                       "(velocity Verlet: 2)"),
    ]
    damped = dshaft.scenes.ball_chain(restitution=0.3)
    run = dshaft.run(damped, duration=8.0, receivers={"acceleration": list(range(100))},
                     sample_every=1, dtype=dtype)
    total = np.asarray(run.energy["total"])
    balance = float(np.max(np.abs(total - total[0])) / total[0])
    cases.append(make_case(
        "chain_energy_balance", balance, 0.0, "1", 2e-3, rel_error=balance,
        note="e = 0.3: kinetic + elastic + dissipated, max deviation over 8 s"))
    if plots:
        draw.chain_wave(plots / "fig5_9_chain_wave.png", np.asarray(run.times),
                        np.asarray(run.receivers["acceleration"])[:, :, 2])
    return cases


def stress_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Love-Weber stress of a uniformly strained central-spring FCC block: C11."""
    d, kn, eps = 0.1, 1e6, 1e-7
    scene = dshaft.scenes.fcc_block(cells=(3, 3, 3), spacing=d, kn=kn, fixed="none")
    scene = dataclasses.replace(scene, params=cast(scene.params, dtype))
    strain = scene.config.reference @ np.diag([0, 0, eps])
    state = scene.state._replace(displacement=jnp.asarray(strain, dtype))
    volume = float(scene.config.n_bonds / 6 * d**3 / np.sqrt(2.0))  # weak: keeps dtype
    sigma = np.asarray(average_stress(scene, state, volume=volume))
    c11 = sigma[2, 2] / eps
    return [make_case("love_weber_c11", c11, reference.fcc_c11(kn, d), "Pa", 1e-5,
                      note="uniaxial strain 1e-7, C11 = 2 kn / a")]


THERMAL = dict(spacing=0.05, kn=1e7, expansion=1e-5, temperature_change=20.0)
HEATING_STEPS = 4


def _heated_block(cells, periodic, eps_max=None):
    p = THERMAL
    scene = dshaft.scenes.fcc_block(cells=cells, spacing=p["spacing"], kn=p["kn"],
                                    fixed="none", periodic=periodic, eps_max=eps_max)
    return scene.with_params(expansion=p["expansion"],
                             temperature_change=p["temperature_change"])


def thermal_stress_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """Thermal stress of restrained lattices and a free block heated uniformly."""
    p = THERMAL
    d, kn, alpha, dT = p["spacing"], p["kn"], p["expansion"], p["temperature_change"]
    double = is_double(dtype)
    tol = 1e-12 if double else 1e-5
    youngs = reference.fcc_youngs_100(kn, d)
    # Held along z only.
    n = 4 if fast else 8
    bar = _heated_block((n, n, 2), (False, False, True))
    relaxed = dshaft.relax(bar, tol=tol, dtype=dtype)
    volume = float(bar.config.n_bonds / 6 * d**3 / np.sqrt(2.0))
    sigma = np.asarray(average_stress(bar, relaxed.state, volume=volume))
    lateral = max(abs(sigma[0, 0]), abs(sigma[1, 1])) / (youngs * alpha * dT)
    cases = [make_case(
        "thermal_stress_restrained", -sigma[2, 2],
        reference.fcc_restrained_thermal_stress(kn, d, alpha, dT, "uniaxial"), "Pa",
        0.02, passed=None if relaxed.converged else False,
        note=f"{n} x {n} cells periodic along z, heated {dT:g} K, alpha {alpha:g}/K, "
             f"adaptive DR {relaxed.iterations} it; E alpha dT, E = 4 kn/(3 a); "
             f"lateral |stress|/(E alpha dT) {lateral:.1e}; the free surfaces' share "
             "falls as 1/n^2")]
    # Held in every direction.
    block = _heated_block((3, 3, 3), (True, True, True))
    run = dshaft.run(block, n_steps=100, energy=False, dtype=dtype)
    sigma = np.asarray(average_stress(block, run.final.state))
    moved = float(np.abs(np.asarray(run.final.displacement)).max())
    cases.append(make_case(
        "thermal_stress_restrained_block", -sigma[2, 2],
        reference.fcc_restrained_thermal_stress(kn, d, alpha, dT, "full"), "Pa",
        1e-9 if double else 1e-5,
        note=f"periodic on every axis, 100 steps ({run.summary['backend']}), max |u| "
             f"{moved:.1e} m; E alpha dT/(1 - 2 nu) = 4 kn alpha dT/a"))
    # Free, with a cut-off at half a bond's thermal lengthening, heated in
    # increments, each relaxed from the last (a sudden heating's dynamic overshoot
    # would crack the corners: not the quasi-static case).
    m = 3 if fast else 6
    free = _heated_block((m, m, m), (False, False, False), eps_max=0.5 * alpha * dT * d)
    iterations = 0
    with expected_path():
        for step in range(1, HEATING_STEPS + 1):
            free = free.with_params(temperature_change=dT * step / HEATING_STEPS)
            relaxed = dshaft.relax(free, tol=tol, dtype=dtype)
            free = free.with_state(relaxed.state)
            iterations += relaxed.iterations
    broken = int(np.sum(~np.asarray(relaxed.state.bond_intact)))
    sigma = np.asarray(average_stress(free, relaxed.state))
    ratio = float(np.abs(sigma).max() / (youngs * alpha * dT))
    limit = 1e-9 if double else 1e-3
    growth = np.ptp(np.asarray(relaxed.position), axis=0) / np.ptp(
        free.config.reference, axis=0) - 1
    worst = float(np.max(np.abs(growth / (alpha * dT) - 1)))
    cases += [
        make_case("thermal_stress_free", ratio, 0.0, "1", limit, rel_error=ratio,
                  passed=ratio <= limit and broken == 0 and relaxed.converged,
                  note=f"{4 * m**3} particles heated {dT:g} K in {HEATING_STEPS} "
                       f"steps, adaptive DR ({iterations} it); max |stress|/(E alpha dT); "
                       f"{broken} of {free.config.n_bonds} bonds broken (pass: 0) "
                       "with eps_max half the thermal lengthening"),
        make_case("thermal_stress_free_expansion", float(np.mean(growth)), alpha * dT,
                  "1", 1e-8 if double else 1e-3, rel_error=worst,
                  note="growth of the extent along x, y and z (worst) against "
                       "alpha dT"),
    ]
    return cases


PRODUCERS = [
    Producer(("stack_energy_initial", "stack_energy_drift", "stack_static_top",
              "stack_dr_speedup"), stack_cases),
    Producer(("block_dr_speedup",), block_cases),
    Producer(("chain_wave_error", "chain_wave_order", "chain_energy_balance"),
             chain_cases),
    Producer(("love_weber_c11",), stress_cases),
    Producer(("thermal_stress_restrained", "thermal_stress_restrained_block",
              "thermal_stress_free", "thermal_stress_free_expansion"),
             thermal_stress_cases),
]
