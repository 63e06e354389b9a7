"""The inversion's 1-D forward model: a lumped-mass rod on a fixed grid, fast and
differentiable in every number the inversion seeks.

It is ``dshaft.scenes.pile_1d``'s physics (node masses ``rho A dz``, bonds
``E A / dz``, Novak's shaft springs ``2.75 G`` and radiation dashpots
``2 pi R rho_s Vs`` per unit length, dshaft's velocity-Verlet step with the
dashpots on the half-step velocity: ``integrate`` reproduces ``dshaft.run`` on a
``pile_1d`` scene to round-off, ``tests/test_inverse_rod.py``), written as one
``lax.scan`` over a few hundred nodes instead of the engine's generic bond kernel
(about 50 times faster per step, which is what makes multi-start fits and
evidence estimates affordable), with two changes that make the length and the toe
continuous unknowns on a grid that does not move:

- Travel time. The grid is fixed in travel time, not depth (``Grid``).
- Length. The grid runs past the longest plausible shaft. A node's concrete share
  is ``f(z) = sigma((L - z)/w)`` (``w`` a third of a segment); below the toe the
  rod continues as a column of the same wave speed and ``toe_ratio`` times the
  shaft's impedance, ending in an absorbing layer (``TAIL``). A semi-infinite 1-D column of
  impedance ``Z_t`` is exactly a dashpot ``Z_t`` on the toe, so the toe reflects
  ``(1 - toe_ratio)/(1 + toe_ratio)``: about 0.9 on soft soil, 0.3 on rock (the
  Lysmer toe of ``pile_1d`` adds a spring, which this leaves out). Keeping the
  column's wave speed the shaft's keeps every node's frequency, so one time step
  is stable for every length and toe.
- Defects. The section over the nominal one is ``a(z) = 1 + sum (r_j - 1)
  b_j(z)`` with ``piles.band`` indicators: ``r < 1`` a neck (or an inclusion, or
  a void: a 1-D rod sees only the impedance), ``r > 1`` a bulge. The area a neck
  loses is filled with the prior soil, in parallel, as in ``pile_1d``: its
  stiffness is negligible, but its density keeps the impedance of a neck of
  area ratio 0.7 at 0.81 of the shaft's.

Coordinates are positive down; the hammer force pushes the head down and the
head velocity is positive down, as in ``inverse.Record``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from dshaft.scenes import piles
from dshaft.scenes.pile_1d import SHAFT_SPRING

# Fraction of the uniform chain's critical step (dz / c) at the fastest speed
# sought; the shaft dashpots lower it by far less than this leaves.
SAFETY = 0.9
# Segments per pulse length c T (the shortest the pulse carries much energy at).
SEGMENTS_PER_PULSE = 14.0
# Segment length bounds at the fastest wave speed, m.
DZ_RANGE = (0.04, 0.3)
# Segments the grid runs past the longest plausible shaft: the toe column's
# absorbing end, a mass-proportional damping ``m ABSORB / dt`` growing
# quadratically over them (a matched dashpot on the last node alone is unstable
# at this step: its damping ratio is above one).
TAIL = 16
ABSORB = 0.6
# Without a soil log (one prior layer), the soil is fitted in this many equal
# parts of the length (``Grid.parts``).
SOIL_PARTS = 4
# The toe's edge over the defects' (a third of a segment): with the geometric-mean
# bonds of ``arrays``, the drop to a column of 0.02 of the impedance raises the
# highest frequency by about 5 %, inside ``SAFETY``.
TOE_EDGE = 1.5


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """The fixed discretisation of one inversion, in travel time: ``n`` nodes
    ``dtau`` s of travel apart from the head (``dz = c dtau`` m at wave speed
    ``c``), time step ``dt``, ``n_steps`` steps, the nominal section and the prior
    soil's layers.

    A grid fixed in travel time rather than in depth keeps the Courant number
    ``dt / dtau`` the same for every wave speed, so the rod's numerical dispersion
    does not change with ``c``: in a uniform soil the head record depends on the
    length and the wave speed only through ``2 L / c``, as the continuum's does
    (a grid fixed in depth makes that ridge ripple, and the ripples pin ``c``
    falsely)."""

    dtau: float
    n: int
    dt: float
    n_steps: int
    radius: float
    density: float
    soil: tuple  # the prior's layers as dicts (top, bottom, shear_wave_speed, ...)
    # Equal parts of the length, each with its own soil speed scale: a change of
    # soil reflects like a change of section, and a fit of one uniform soil to a
    # layered site reports the layering as defects. The parts are fractions of
    # the fitted length, not depths, so that they keep the record a function of
    # 2 L / c alone; a soil log's layers (in m) are fitted layer by layer instead.
    parts: int = 1
    pulse: float = 1e-3  # s, the pulse width the toe's stiffness is scaled by
    nominal: float = 1.0  # m, the as-built length (the soil log's depths' scale)

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def tau(self) -> np.ndarray:
        """(n,) s: each node's one-way travel time from the head."""
        return self.dtau * np.arange(self.n)

    @property
    def times(self) -> np.ndarray:
        """(n_steps + 1,) s: the model's sample times from the blow's start."""
        return self.dt * np.arange(self.n_steps + 1)


def make_grid(prior, pulse_width: float, duration: float) -> Grid:
    """The grid for a ``ShaftPrior``: segments of ``T / SEGMENTS_PER_PULSE`` of
    travel (``T`` the pulse width), to ``TAIL`` segments past the longest travel
    time ``L_hi / c_lo``, and a step of ``SAFETY dtau`` for ``duration`` s."""
    c_lo, c_hi = prior.wave_speed_range
    dz = float(np.clip(c_hi * pulse_width / SEGMENTS_PER_PULSE, *DZ_RANGE))
    # At least 4 segments over the shortest shaft.
    dz = min(dz, prior.length_range[0] / 4.0)
    dtau = dz / c_hi
    n = int(math.ceil(prior.length_range[1] / c_lo / dtau)) + TAIL
    dt = SAFETY * dtau
    return Grid(dtau=dtau, n=n, dt=dt, n_steps=int(math.ceil(duration / dt)),
                radius=0.5 * prior.diameter, density=float(prior.density),
                soil=tuple(s.as_params() for s in prior.soil),
                parts=SOIL_PARTS if len(prior.soil) == 1 else 1,
                pulse=float(pulse_width), nominal=float(prior.length))


def tributary(n: int) -> np.ndarray:
    """(n,) each node's share of a segment (half at the ends)."""
    out = np.ones(n)
    out[[0, -1]] = 0.5
    return out


def arrays(grid: Grid, shaft: dict):
    """(mass (n,), bond stiffness (n-1,), spring (n,), dashpot (n,)) of the rod for
    the physical numbers in ``shaft``: ``wave_speed``, ``length``,
    ``shaft_stiffness`` and ``shaft_damping`` (scales of the soil's Novak spring
    and dashpot), ``soil_speed`` (optional: per prior layer, a scale of its
    shear-wave speed), ``soil_parts`` (optional: per ``Grid.parts``, a scale of
    the shear-wave speed), ``toe_ratio``, ``toe_stiffness`` (optional: the toe
    spring over ``2 pi rho c A / T``), and ``defects``: ``top``, ``thickness``, ``area_ratio`` (arrays
    of equal length, possibly empty)."""
    c, length = shaft["wave_speed"], shaft["length"]
    dz = c * grid.dtau
    w = dz / 3.0  # the smooth indicators' edge width
    depth = c * jnp.asarray(grid.tau)
    defects = shaft["defects"]
    z0 = grid.density * c * grid.area  # the nominal impedance rho c A
    youngs = grid.density * c**2

    speeds = shaft.get("soil_speed", (1.0,) * len(grid.soil))
    # The soil log's depths are read as fractions of the as-built length: a log's
    # layer boundaries (uncertain themselves, their speeds more so) would
    # otherwise pin the wave speed through the weak echoes of the soil, and pin
    # it wrongly when the log's speeds are off.
    stretch = length / grid.nominal
    layers = [dict(s, top=s["top"] * stretch, bottom=s["bottom"] * stretch,
                   shear_wave_speed=s["shear_wave_speed"] * k)
              for s, k in zip(grid.soil, speeds)]
    parts = shaft.get("soil_parts", (1.0,) * grid.parts)
    cuts = [{"top": j * length / grid.parts, "bottom": (j + 1) * length / grid.parts}
            for j in range(grid.parts)]

    def soil(z):
        """(E Pa, rho kg/m^3, G Pa, rho Vs) of the soil at depths ``z``."""
        weights = piles.layer_weights(z, layers, dz / 4.0)
        scale = sum(wk * k for wk, k in zip(piles.layer_weights(z, cuts, dz / 4.0),
                                            parts))
        out = [sum(wk * f(s) for wk, s in zip(weights, layers)) for f in (
            piles.soil_youngs, lambda s: s["density"],
            lambda s: s["density"] * s["shear_wave_speed"] ** 2,
            lambda s: s["density"] * s["shear_wave_speed"])]
        return out[0] * scale**2, out[1], out[2] * scale**2, out[3] * scale

    def section(z):
        """(stiffness, mass) of the section over the nominal concrete's, and the
        concrete share: a neck's lost area is filled with the soil (its density
        keeps a soil-filled neck's impedance above its concrete area ratio)."""
        a = jnp.ones_like(z)
        lost = jnp.zeros_like(z)
        for top, h, r in zip(defects["top"], defects["thickness"],
                             defects["area_ratio"]):
            b = piles.band(z, top, h, w)
            a = a + (r - 1.0) * b
            lost = lost + jnp.maximum(1.0 - r, 0.0) * b
        e_s, rho_s, _, _ = soil(z)
        # Concrete against the toe column (``TOE_EDGE``).
        share = piles.sigmoid((length - z) / (TOE_EDGE * w))
        below = (1.0 - share) * shaft["toe_ratio"]
        return (share * (a + lost * e_s / youngs) + below,
                share * (a + lost * rho_s / grid.density) + below, share)

    a_node, a_mass, share = section(depth)
    # A bond's section is the geometric mean of its nodes': with the section at
    # the bond's midpoint, a sharp drop leaves a light node on a stiff bond,
    # whose frequency exceeds the uniform chain's (unstable at this step); with
    # the geometric mean, Gershgorin's bound rises only by (q + 1/q + 2)/4 for a
    # section ratio q^2 between neighbours.
    a_stiff = jnp.sqrt(a_node[:-1] * a_node[1:])
    length_of = dz * jnp.asarray(tributary(grid.n))
    mass = z0 / c * a_mass * length_of
    stiffness = z0 / grid.dtau * a_stiff
    _, _, g, rho_vs = soil(depth)
    spring = shaft["shaft_stiffness"] * SHAFT_SPRING * g * length_of * share
    dashpot = (shaft["shaft_damping"] * 2.0 * math.pi * grid.radius * rho_vs *
               length_of * share)
    # The toe's spring (Lysmer's analog has one; a rock toe's dominates at the
    # pulse's frequencies), spread over the nodes at the toe by the concrete
    # share's drop across each node's segment.
    if "toe_stiffness" in shaft:
        drop = (piles.sigmoid((length - depth + 0.5 * dz) / (TOE_EDGE * w)) -
                piles.sigmoid((length - depth - 0.5 * dz) / (TOE_EDGE * w)))
        spring = spring + shaft["toe_stiffness"] * z0 * 2.0 * math.pi / grid.pulse * drop
    ramp = np.clip(np.arange(grid.n) - (grid.n - TAIL - 1), 0, None) / TAIL
    dashpot = dashpot + mass * jnp.asarray(ABSORB / grid.dt * ramp**2)
    return mass, stiffness, spring, dashpot


def integrate(mass, stiffness, spring, dashpot, load, dt):
    """Head velocity (n_steps + 1,) of the rod under the head force ``load``
    (n_steps + 1,) N at ``dt k``: dshaft's velocity Verlet (``mechanics.
    integrator``), the dashpots on the half-step velocity, the load at the step's
    end time."""
    n = mass.shape[0]
    inv_m = 1.0 / mass

    def internal(u, v_half):
        e = u[1:] - u[:-1]
        fb = stiffness * e
        f = jnp.zeros(n, u.dtype).at[:-1].add(fb).at[1:].add(-fb)
        return f - spring * u - dashpot * v_half

    def step(carry, f_load):
        u, v, f = carry
        v_half = v + 0.5 * dt * f * inv_m
        u = u + dt * v_half
        f = internal(u, v_half).at[0].add(f_load)
        v = v_half + 0.5 * dt * f * inv_m
        return (u, v, f), v[0]

    zero = jnp.zeros(n, mass.dtype)
    f0 = zero.at[0].add(load[0])
    _, head = jax.lax.scan(step, (zero, zero, f0), load[1:])
    return jnp.concatenate([jnp.zeros(1, head.dtype), head])


def half_sine(times, width, shape=1.0):
    """``sin(pi t / T)^shape`` for ``0 <= t <= T``, else 0 (unit peak)."""
    s = jnp.sin(jnp.pi * jnp.clip(times / width, 0.0, 1.0))
    return jnp.where(times < width, jnp.clip(s, 1e-12, 1.0) ** shape, 0.0)


def head_velocity(grid: Grid, shaft: dict, load):
    """Head velocity (n_steps + 1,) at ``grid.times`` under ``load`` (the same
    length: the head force, N)."""
    return integrate(*arrays(grid, shaft), load, grid.dt)
