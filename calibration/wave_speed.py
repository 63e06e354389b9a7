"""Differentiable wave-speed measurement on an FCC lattice specimen.

``measure_wave_speed(scene, direction, mode, kind)`` builds a long specimen of the
scene's lattice (its spacing ``d``, bonds, ``k_n``, ``k_s``, masses, damping and
rotational degrees of freedom), starts a smooth pulse in it and measures the speed
from two receiver layers with a differentiable estimator.

Specimen (all lengths in units of the pulse width ``W``, default 24 d):

- ``kind="bulk"``: a column one repeat cell wide, periodic across x and y, so that
  every layer moves as a plane (the laterally constrained P-wave, or a plane S-wave);
- ``kind="bar"``: a column about ``bar_width`` d wide with free lateral surfaces
  (the bar speed ``sqrt(E/rho)`` for ``W`` much larger than the width).
- The initial velocity is a Hann bump ``v(z) = A cos^2(pi (z - z0)/W)`` for
  ``|z - z0| < W/2`` (along z for P, along x for S), centred at ``z0 = 2.5 W``. It
  splits into two pulses running -z and +z; receiver layers sit at ``z0 + W`` and
  ``z0 + 2 W`` and the top at ``z0 + 4 W``, so that neither the pulse reflected at the
  bottom nor the one from the top reaches a receiver before the record ends at
  ``t_end = 4 W / c_nom`` (``c_nom`` a nominal speed that only places the window;
  a measured speed outside [0.8, 1.3] c_nom triggers one re-run with c_nom = c).

Estimator: the travel-time moment. At each receiver layer k the energy-weighted
arrival time is ``t_k = sum_n w_n t_n E_k(t_n) / sum_n w_n E_k(t_n)`` with
``E_k = sum_{i in layer k} v_i^2`` (the polarised velocity component) and ``w`` a
cosine taper over the last 0.5 W / c_nom of the record; the speed is
``c = (z_2 - z_1) / (t_2 - t_1)``. Why this estimator:

- It is a ratio of smooth sums of the simulated record, so it is differentiable
  everywhere in the parameters (no arg-max, no threshold crossing, no peak picking,
  whose derivative is zero or undefined, and no softmax temperature to tune).
- By Parseval, for a linear, lossless medium the centroid of ``|v(t)|^2`` at
  distance z is ``z <1/v_g>`` plus a constant, where ``<1/v_g>`` is the group
  slowness averaged over the pulse's power spectrum; the difference of two
  receivers removes the constant. In the long-wave limit ``v_g -> c``. The smooth
  Hann pulse keeps its spectrum compact (``<k^2> = 4 pi^2/(3 W^2)``), so the
  dispersion bias of a lattice with layer spacing h, about ``<(k h)^2>/8``, is
  below 0.2 % at W = 24 d.
- Cross-correlation with a soft arg-max would need a temperature that trades bias
  against smoothness; the moment has neither.

With damping (``params["damping"] > 0``) the spectrum changes between receivers and
the estimator measures an energy-velocity average; calibrations are made undamped.

SI units: metres, seconds, kg; speeds in m/s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks, lattice, scenes
from dshaft import params as schema
from dshaft._util import cast, concrete, working_dtype
from dshaft.errors import InputError
from dshaft.mechanics import terms, timestep
from dshaft.mechanics.simulator import expected_path, make_simulator
from dshaft.rollout import rollout

DEFAULT_WIDTH = 24.0  # pulse width W in units of the spacing d
N_SAMPLES = 160  # record samples over t_end (40 per pulse duration W / c_nom)
SAFETY = 0.5  # fraction of the critical time step
ORIENTATIONS = ("100", "110", "111")
MODES = ("p", "s")
KINDS = ("bulk", "bar")
# The parameter schema's terms a bonded specimen uses: its values come from the scene.
LATTICE_TERMS = ("inertia", "bonds")


@dataclasses.dataclass(frozen=True)
class Specimen:
    """A measurement specimen: static layout, polarisation and receiver layers.

    ``scene`` carries the initial Hann pulse in its state; ``layers`` are two tuples
    of node indices at heights ``z`` (m); ``component`` 2 (P) or 0 (S).
    """

    scene: object
    orientation: str
    kind: str
    mode: str
    width: float  # W, m
    layers: tuple
    z: tuple
    component: int
    lambda_n: float  # omega_max^2 per unit kn/m, 1/s^2 * kg/(N/m)
    lambda_s: float

    def __hash__(self):
        return hash((self.scene.config, self.mode, self.layers, self.width))

    def __eq__(self, other):
        return isinstance(other, Specimen) and hash(self) == hash(other) and (
            self.scene.config == other.scene.config and self.mode == other.mode
            and self.layers == other.layers and self.width == other.width
        )


def _layer_cell(orientation: str, spacing: float) -> float:
    """Length along z of one generating cell of ``lattice.fcc_box``, m."""
    return {"100": math.sqrt(2.0), "110": 1.0, "111": math.sqrt(2.0 / 3.0)}[
        orientation
    ] * spacing


def _lateral_cells(orientation: str, kind: str, bar_width: float) -> tuple[int, int]:
    if kind == "bulk":
        return (1, 1)
    cell = {"100": (math.sqrt(2.0), math.sqrt(2.0)), "110": (math.sqrt(2.0), 1.0),
            "111": (1.0, math.sqrt(3.0))}[orientation]
    return tuple(max(2, round(bar_width / c)) for c in cell)


@functools.lru_cache(maxsize=32)
def build_specimen(spacing: float, orientation: str, kind: str, mode: str,
                   shear: bool, rotations: bool, width_d: float = DEFAULT_WIDTH,
                   bar_width: float = 4.0, length_w: float = 6.5) -> Specimen:
    """The specimen of the module docstring (cached per layout)."""
    checks.choice("orientation", orientation, ORIENTATIONS)
    checks.choice("kind", kind, KINDS)
    checks.choice("mode", mode, MODES)
    if kind == "bar" and mode == "s":
        raise InputError("kind='bar' measures the bar (rod) speed: use mode='p'")
    width = float(width_d) * spacing
    nz = math.ceil(length_w * width / _layer_cell(orientation, spacing))
    nx, ny = _lateral_cells(orientation, kind, bar_width)
    periodic = (kind == "bulk", kind == "bulk", False)
    scene = scenes.fcc_block(
        cells=(nx, ny, nz), spacing=spacing, density=1.0, kn=1.0,
        ks=1.0 if shear else 0.0, fixed="none", orientation=orientation,
        periodic=periodic, rotations=rotations,
    )
    ref = scene.config.reference
    z = ref[:, 2]
    z0 = 2.5 * width
    component = 2 if mode == "p" else 0
    bump = np.where(np.abs(z - z0) < 0.5 * width,
                    np.cos(np.pi * (z - z0) / width) ** 2, 0.0)
    velocity = np.zeros_like(ref)
    velocity[:, component] = 1e-3 * bump
    scene = scene.with_state(scene.state._replace(velocity=velocity))
    levels = np.unique(np.round(z / spacing, 6)) * spacing
    layers, heights = [], []
    for target in (z0 + width, z0 + 2.0 * width):
        level = levels[np.argmin(np.abs(levels - target))]
        layers.append(tuple(int(i) for i in np.nonzero(np.abs(z - level) < 1e-6 * spacing
                                                       + 1e-12)[0]))
        heights.append(float(level))
    lam_n, lam_s = _stiffness_eigen_bounds(scene.config)
    return Specimen(scene, orientation, kind, mode, width, tuple(layers),
                    tuple(heights), component, lam_n, lam_s)


def _stiffness_eigen_bounds(config) -> tuple[float, float]:
    """omega_max^2 of the specimen for (kn, ks, m) = (1, 0, 1) and (0, 1, 1).

    Since K(kn, ks) = kn K_n + ks K_s with both parts positive semi-definite,
    ``omega_max^2 <= (kn lambda_n + ks lambda_s) / m``: a stability bound that can be
    evaluated on traced parameters (vmapped batches).
    """
    base = {"mass": np.float64(1.0), "kn": np.float64(1.0), "ks": np.float64(0.0)}
    lam_n = timestep.omega_max(config, base) ** 2
    lam_s = 0.0
    if config.shear:
        lam_s = timestep.omega_max(config, {**base, "kn": np.float64(0.0),
                                            "ks": np.float64(1.0)}) ** 2
    return float(lam_n), float(lam_s)


def stable_dt(spec: Specimen, mass, kn, ks):
    """SAFETY x the critical step bound 2/omega_max, s (works on traced values)."""
    omega2 = (kn * spec.lambda_n + ks * spec.lambda_s) / mass
    return SAFETY * 2.0 / jnp.sqrt(omega2)


def nominal_coefficients(spec: Specimen) -> tuple[float, float]:
    """(a_n, a_s) with the nominal speed ``c = f d sqrt((a_n kn + a_s ks)/m)``.

    The long-wave limit of the dynamical matrix without rotations: the eigenvalue
    of ``(1/2m) sum_b (r_b . z)^2 K_b`` for the polarisation, with ``K_b = kn n n^T +
    ks (I - n n^T)`` over the 12 bonds of a node (r_b in units of d). ``f`` is 1,
    or 0.85 for a bar (roughly sqrt(E/M) of the lattice). Only places the window.
    """
    rot = lattice.ROTATIONS[spec.orientation]
    vectors = (lattice.NEIGHBOUR_VECTORS / math.sqrt(2.0)) @ rot.T
    a_n = a_s = 0.0
    c = spec.component
    for r in vectors:
        n = r / np.linalg.norm(r)
        a_n += 0.5 * r[2] ** 2 * n[c] ** 2
        a_s += 0.5 * r[2] ** 2 * (1.0 - n[c] ** 2)
    return float(a_n), float(a_s)


def nominal_speed(spec: Specimen, mass, kn, ks):
    """Nominal long-wave speed, m/s (see ``nominal_coefficients``); traceable."""
    a_n, a_s = nominal_coefficients(spec)
    factor = 0.85 if spec.kind == "bar" else 1.0
    d = spec.scene.config.lattice_spacing
    value = factor * d * ((a_n * kn + a_s * ks) / mass) ** 0.5
    return float(value) if isinstance(value, (float, np.floating)) else value


def steps_per_sample(spec: Specimen, t_end: float, dt_max: float) -> int:
    """Smallest integer k with t_end / (N_SAMPLES k) <= dt_max."""
    return max(1, math.ceil(t_end / (N_SAMPLES * dt_max) - 1e-9))


@functools.lru_cache(maxsize=64)
def speed_function(spec: Specimen, every: int):
    """Jitted ``speed(params, dt, t_end) -> c`` (m/s) for this specimen.

    ``params`` is a mechanics params dict (scalars); ``dt`` the time step (s); the
    run covers ``N_SAMPLES * every`` steps, which should reach ``t_end`` (s).
    """
    config = spec.scene.config
    with expected_path():
        # The specimen is calibration's, not the user's: its path (generic with
        # shear springs) is expected and recorded on ``sim.backend``.
        sim = make_simulator(config, spec.scene.params)
    state0 = spec.scene.state
    idx = np.asarray(spec.layers[0] + spec.layers[1], np.int64)
    n1 = len(spec.layers[0])
    comp = spec.component
    z1, z2 = spec.z

    def observe(params, state):
        return state.velocity[idx, comp]

    def speed(params, dt, t_end):
        dtype = dt.dtype
        state = sim.init(params, cast(state0, dtype))
        _, record = rollout(sim, observe, params, state, N_SAMPLES, every, dt)
        times = dt * every * jnp.arange(1, N_SAMPLES + 1, dtype=dtype)
        taper_start = t_end - 0.125 * t_end
        phase = jnp.clip((times - taper_start) / (t_end - taper_start), 0.0, 1.0)
        weight = jnp.where(times <= t_end, 0.5 * (1.0 + jnp.cos(jnp.pi * phase)), 0.0)
        energy1 = jnp.sum(record[:, :n1] ** 2, axis=1)
        energy2 = jnp.sum(record[:, n1:] ** 2, axis=1)
        t1 = jnp.sum(weight * times * energy1) / jnp.sum(weight * energy1)
        t2 = jnp.sum(weight * times * energy2) / jnp.sum(weight * energy2)
        return (z2 - z1) / (t2 - t1)

    return jax.jit(speed)


def specimen_params(scene_params: dict, dtype) -> dict:
    """The specimen's params, ``dtype`` jax scalars: the scene's values of every
    parameter of the lattice terms of the schema (``LATTICE_TERMS``: mass and the
    bond law's kn, ks, damping, ...), which must be scalars, and the schema's
    defaults for all others (no gravity, no contact law, no loads). A lattice
    parameter missing from ``scene_params`` takes its default too."""
    out = cast(terms.scene_params(), dtype)
    lattice_terms = schema.terms(terms.KIND)
    for term in LATTICE_TERMS:
        for p in lattice_terms[term]:
            if p.name not in scene_params:
                continue
            value = scene_params[p.name]
            if np.ndim(value) != 0:
                raise InputError(
                    f"measure_wave_speed needs a uniform lattice: params[{p.name!r}] "
                    f"has shape {np.shape(value)}; give a scalar")
            out[p.name] = jnp.asarray(value, dtype)
    return out


def run_speed(spec: Specimen, params: dict, c_nom: float, dtype,
              dt: float | None = None):
    """One measurement in ``dtype``: (speed, dt used, every) with the window placed
    at ``c_nom`` (m/s); ``params`` as from ``specimen_params``."""
    mass, kn, ks = (float(concrete(params[k])) for k in ("mass", "kn", "ks"))
    dt_max = float(stable_dt(spec, mass, kn, ks if spec.scene.config.shear else 0.0))
    t_end = 4.0 * spec.width / c_nom
    every = steps_per_sample(spec, t_end, dt_max if dt is None else float(dt))
    step = t_end / (N_SAMPLES * every) if dt is None else float(dt)
    if step > dt_max / SAFETY:
        raise InputError(f"dt={step:.4g} s exceeds the critical step "
                         f"{dt_max / SAFETY:.4g} s")
    fn = speed_function(spec, every)
    c = fn(params, jnp.asarray(step, dtype), jnp.asarray(t_end, dtype))
    return c, step, every


class SpeedMeasurement(NamedTuple):
    """What ``measure_speed`` returns: ``speed`` (m/s, a jax scalar, differentiable
    in the scene's params), the time step ``dt`` (s) and ``speed_hint`` (m/s) of the
    last run, and the number of ``simulations`` (1, or 2 when the window was
    re-placed)."""

    speed: jax.Array
    dt: float
    speed_hint: float
    simulations: int


def measure_speed(scene, direction: str = "z", mode: str = "p", kind: str = "bulk",
                  width: float = DEFAULT_WIDTH, speed_hint: float | None = None,
                  dt: float | None = None, dtype=None) -> SpeedMeasurement:
    """``measure_wave_speed`` with the run's details: a ``SpeedMeasurement``
    (``dt`` and ``speed_hint`` repeat the measurement with a fixed window)."""
    checks.choice("direction", direction, ("z",) + ORIENTATIONS)
    checks.choice("mode", mode, MODES)
    checks.choice("kind", kind, KINDS)
    checks.positive("width", width)
    dtype = working_dtype(dtype)
    config = scene.config
    if config.lattice_spacing <= 0 or config.n_bonds == 0:
        raise InputError("measure_wave_speed needs a bonded lattice scene (fcc_block)")
    orientation = config.orientation if direction == "z" else direction
    spec = build_specimen(float(config.lattice_spacing), orientation, kind, mode,
                          bool(config.shear), bool(config.rotations), float(width))
    params = specimen_params(scene.params, dtype)
    if speed_hint is None:
        conc = {k: float(concrete(params[k])) for k in ("mass", "kn", "ks")}
        speed_hint = nominal_speed(spec, conc["mass"], conc["kn"],
                                   conc["ks"] if config.shear else 0.0)
    else:
        checks.positive("speed_hint", speed_hint, "m/s")
    c, step, _ = run_speed(spec, params, float(speed_hint), dtype, dt)
    sims = 1
    value = float(concrete(c))
    if not 0.8 <= value / speed_hint <= 1.3:
        # The window was placed for another speed: once more, centred on this one.
        speed_hint = value
        c, step, _ = run_speed(spec, params, float(speed_hint), dtype, dt)
        sims += 1
    return SpeedMeasurement(c, float(step), float(speed_hint), sims)


def measure_wave_speed(scene, direction: str = "z", mode: str = "p",
                       kind: str = "bulk", width: float = DEFAULT_WIDTH,
                       speed_hint: float | None = None, dt: float | None = None,
                       dtype=None) -> jax.Array:
    """Wave speed (m/s) of ``scene``'s lattice, differentiable in ``scene.params``.

    scene: a bonded lattice scene (``dshaft.scenes.fcc_block``) with scalar
      ``mass``, ``kn``, ``ks``, ``damping``; its spacing, orientation, shear springs
      and rotational degrees of freedom define the specimen.
    direction: "z" (the scene's z axis, i.e. its orientation) or a crystal
      direction "100", "110", "111".
    mode: "p" or "s" (S polarised along the specimen's x axis).
    kind: "bulk" (laterally periodic) or "bar" (free lateral surfaces; P only).
    width: pulse width W in units of the spacing (longer: less dispersion bias).
    speed_hint: nominal speed for the record window (default: the long-wave
      estimate of ``nominal_speed``); dt: fixed time step (s), default
      ``SAFETY x`` the critical bound with the record length rounded to whole steps.
    dtype: "float32"/"float64" (default: float64 when jax_enable_x64 is on).

    ``measure_speed`` takes the same arguments and also returns the time step,
    window and number of simulations. See the module docstring for the specimen
    and the estimator.
    """
    return measure_speed(scene, direction, mode, kind, width, speed_hint, dt,
                         dtype).speed
