"""Dynamic relaxation (DR): the static equilibrium of a scene by damped dynamics.

Methods (all converge on the out-of-balance force ratio
``||R_free|| / ||F_applied,free||``, R the resultant force on each free node,
F_applied the gravity and load forces, not on a fixed iteration count):

- ``"viscous"``: the scene's own dynamics with its contact dashpots (the seed's
  "normal DR procedure with damping", e.g. restitution 0.2, Fig. 5.8). Pass
  ``restitution=`` to override the damping of every contact for the relaxation.
- ``"adaptive"``: Underwood's adaptive DR (Underwood 1983, "Dynamic relaxation",
  in Computational Methods for Transient Analysis). A global mass-proportional
  damping ``c = 2 omega_1`` is updated every iteration from the Rayleigh quotient
  of the displacement from the start, ``omega_1^2 ~ x.(R_0 - R(x)) / x.M x`` (exact
  for a linear system, where R_0 - R(x) = K x), so the slowest mode is always
  close to critically damped. Iterations scale like omega_max/omega_1 instead of
  (omega_max/omega_1)^2 for fixed viscous damping. This is our reading of the seed's
  "adaptive equilibrium DR".
- ``"local"``: Cundall's local damping ``F_d = -gamma |R| sign(v)`` per degree of
  freedom (PFC's default). Relaxation runs in a ``while_loop`` and is not
  differentiated, so the hard ``sign`` is kept.

The update is the damped central difference
``v+ = ((2 - c h) v- + 2 h R / m) / (2 + c h)``, ``x+ = x + h v+``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft._util import working_dtype
from dshaft.contacts.kinematics import damping_ratio_from_restitution
from dshaft.errors import InputError
from dshaft.mechanics import loads as ld
from dshaft.mechanics import timestep
from dshaft.mechanics.config import MechConfig, engine_params, position
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import make_simulator
from dshaft.mechanics.terms import check_params
from dshaft.scene import Scene

METHODS = ("viscous", "adaptive", "local")


@dataclasses.dataclass
class Relaxed:
    """Result of ``dshaft.relax``.

    position: (N, 3) m at equilibrium. iterations: steps taken. residual: final
    out-of-balance force ratio. history: (iterations,) residual per iteration.
    converged: residual <= tol. dt: pseudo time step, s. state: the final state.
    track: (iterations, n_track, 3) positions of the ``track`` nodes per iteration
    (None unless asked for).
    """

    position: np.ndarray
    iterations: int
    residual: float
    history: np.ndarray
    converged: bool
    method: str
    dt: float
    state: object
    track: np.ndarray | None = None


def _applied(config, params, loads):
    """Gravity plus the given load forces on every node, (N, 3)."""
    mass = ld.masses(config, params)
    force = loads
    if config.gravity:
        force = force.at[:, 2].add(-mass * params["gravity"])
    return force


@functools.lru_cache(maxsize=32)
def _solver(sim, config, method: str, max_iterations: int, gamma: float, track: tuple):
    free = ~np.asarray(ld.driven_mask(config))

    def solve(params, state, dt, tol):
        dtype = state.displacement.dtype
        mass = ld.masses(config, params)[:, None]
        fmask = jnp.asarray(free)[:, None]
        # Loads are held at their t = 0 value for the whole relaxation.
        loads = ld.load_forces(config, params, jnp.zeros((), dtype), dtype)
        applied = jnp.where(fmask, _applied(config, params, loads), 0.0)
        ref = jnp.linalg.norm(applied)
        r0 = jnp.where(fmask, state.force, 0.0)
        ref = jnp.where(ref > 0, ref, jnp.linalg.norm(r0))
        ref = jnp.where(ref > 0, ref, 1.0)
        disp0 = state.displacement
        history = jnp.full((max_iterations,), jnp.nan, dtype)
        tracked = jnp.zeros((max_iterations if track else 0, len(track), 3), dtype)
        track_idx = np.asarray(track, np.int32)

        def residual(s):
            return jnp.linalg.norm(jnp.where(fmask, s.force, 0.0)) / ref

        def body(carry):
            k, s, v, hist, tr = carry
            r = jnp.where(fmask, s.force, 0.0)
            if method == "adaptive":
                x = jnp.where(fmask, s.displacement - disp0, 0.0)
                num = jnp.sum(x * (r0 - r))
                den = jnp.sum(mass * x * x)
                omega2 = jnp.where(den > 0, jnp.maximum(num, 0.0) / jnp.where(den > 0, den, 1.0), 0.0)
                c = 2.0 * jnp.sqrt(omega2)
                v_new = ((2.0 - c * dt) * v + 2.0 * dt * r / mass) / (2.0 + c * dt)
            elif method == "local":
                damp = gamma * jnp.abs(r) * jnp.sign(v)
                v_new = v + dt * (r - damp) / mass
            else:
                v_new = v + dt * r / mass
            v_new = jnp.where(fmask, v_new, 0.0)
            disp = s.displacement + dt * v_new
            f = sim.forces(params, s, disp, v_new, s.angular_velocity, dt)
            s = s._replace(
                displacement=disp,
                velocity=v_new,
                force=f.force + loads,
                bond_intact=f.bond_intact,
                bond_shear=f.bond_shear,
                contacts=f.contacts,
                elastic=f.elastic,
            )
            hist = hist.at[k].set(residual(s))
            if track:
                tr = tr.at[k].set(position(config, s)[track_idx])
            return k + 1, s, v_new, hist, tr

        def cond(carry):
            k, s, _, hist, _ = carry
            last = jnp.where(k > 0, hist[jnp.maximum(k - 1, 0)], jnp.inf)
            return (k < max_iterations) & (last > tol) & ((k == 0) | jnp.isfinite(last))

        v0 = jnp.zeros_like(state.velocity)
        k, s, _, hist, tr = jax.lax.while_loop(
            cond, body, (0, state, v0, history, tracked)
        )
        return k, s, hist, residual(s), tr

    return jax.jit(solve)


def relax(scene: Scene, method: str = "adaptive", tol: float = 1e-6,
          max_iterations: int = 200_000, dt=None, restitution=None,
          gamma: float = 0.8, safety: float = 0.9, track=None, dtype=None,
          kernel: str = "auto") -> Relaxed:
    """Relax ``scene`` to static equilibrium; see the module docstring for methods.

    ``tol``: target out-of-balance force ratio. ``dt``: pseudo time step (default
    ``safety`` x the critical step). ``restitution`` (viscous only) overrides the
    contact damping. ``gamma``: local damping factor (0 < gamma < 1). ``track``:
    node indices whose positions are recorded every iteration (for plots).
    Rotations are held fixed during relaxation. ``dtype`` and ``kernel`` as for
    ``dshaft.run``.
    """
    checks.choice("method", method, METHODS)
    checks.positive("tol", tol)
    if int(max_iterations) != max_iterations or max_iterations < 1:
        raise InputError(f"max_iterations={max_iterations!r} must be a positive integer")
    if not isinstance(scene.config, MechConfig):
        raise InputError("dshaft.relax works on mechanics scenes only")
    check_params(engine_params(scene.config, scene.params), scene.config.n_particles,
                 scene.config.n_bonds)
    if restitution is not None:
        if method != "viscous":
            raise InputError("restitution= applies to method='viscous' only")
        checks.restitution(restitution)
        zeta = float(damping_ratio_from_restitution(np.float64(restitution)))
        scene = scene.with_params(damping=zeta)
    if method == "local":
        checks.in_range("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
    if dt is None and method == "local":
        # Local damping can add up to gamma |R| to the force: shrink the step so
        # that the effective stiffness (1 + gamma) K stays inside the limit.
        safety = safety / np.sqrt(1.0 + gamma)
    # A scene model's params (a shaft in soil) are not the engine's: the time step
    # and the simulator read the arrays it derives.
    engine = engine_params(scene.config, scene.params)
    dt_used, _ = timestep.choose_time_step(scene.config, engine, dt, safety)
    dtype = working_dtype(dtype)
    sim = make_simulator(scene.config, engine, kernel)
    params, state = prepare(scene, dtype, sim)
    n = scene.config.n_particles
    track = tuple(int(i) % n for i in np.atleast_1d(track)) if track is not None else ()
    solve = _solver(sim, scene.config, method, int(max_iterations), float(gamma), track)
    k, final, hist, res, tr = solve(params, state, jnp.asarray(dt_used, dtype),
                                jnp.asarray(tol, dtype))
    k = int(k)
    res = float(res)
    return Relaxed(
        position=np.asarray(position(scene.config, final)),
        iterations=k,
        residual=res,
        history=np.asarray(hist[:k]),
        converged=bool(res <= tol),
        method=method,
        dt=dt_used,
        state=final,
        track=np.asarray(tr[:k]) if track else None,
    )
