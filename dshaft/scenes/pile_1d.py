"""``pile_1d``: a sonic-echo (pulse-echo, ASTM D5882) test on a 1-D lumped-mass rod.

Geometry. ``n_segments + 1`` nodes on the z axis, node ``k`` at depth ``k dz``
(``dz = length / n_segments``; the head at z = 0, the toe at z = -length), joined
by axial bonds (the generic bond kernel: no orientation, no stencil). A node
stands for the rod within half a segment of it (half a segment at the ends).

Section. The nominal section is ``A0 = pi D^2 / 4`` of concrete. With the smooth
indicator ``b(z)`` of each defect's depth band (``piles.band``, edge width
``dz / 4``, so that a depth, thickness or area ratio moves the profile smoothly
and its gradients are finite):

- ``neck``, ``bulge``, ``inclusion``, ``void``: the concrete area is
  ``A0 (1 + sum (area_ratio - 1) b(z))``; the area a neck or an inclusion loses is
  filled by its ``material`` (default the soil at that depth: the layers'
  ``piles.soil_youngs`` and density, blended by ``piles.layer_weights``; nothing
  without soil), in parallel: ``E A = E_c A_c + E_f A_f`` and ``rho A`` likewise.
  A void has no fill. A 1-D rod cannot see a side, so an inclusion's or a void's
  ``angle`` changes nothing.
- ``soft_toe``: over its band the section is ``area_ratio`` concrete and
  ``1 - area_ratio`` of its material (default ``piles.DEBRIS``), in parallel.
- ``crack``: the bonds whose midpoint lies in its band keep ``area_ratio`` of
  their stiffness, ``k (1 - (1 - area_ratio) b(z_mid))``.

Overlapping defects add their changes of section (their sum must leave some
concrete).

A band edge at the head or at the toe is no edge: a defect starting at depth 0 or
reaching the toe (``soft_toe`` always does) is moved past the end by eight edge
widths, so the end node sees it in full rather than half.

Engine arrays. Node masses ``rho A(z_k) dz`` (half at the ends); bond stiffness
``kn = E A(z_mid) / dz`` at the bond's midpoint; no bond dashpots (the rod is
elastic: the soil is the only damping). A uniform chain of masses ``m`` and
springs ``k`` carries waves at ``dz sqrt(k / m) = sqrt(E / rho)``, the bar speed,
and has impedance ``sqrt(k m) = rho c A``.

Soil. Shaft resistance per unit length, the plane-strain model of Novak, Nogami
& Aboul-Ella (1978, J. Eng. Mech. Div. 104(4)), as used for 1-D pile analysis by
Randolph & Simons (1986): a spring ``2.75 G`` (N/m per m) and a radiation dashpot
``2 pi R rho_s Vs`` (N s/m per m), ``G = rho_s Vs^2`` of the layer at each depth
(smooth ``piles.layer_weights``), lumped on the nodes with the same tributary
lengths as the masses (the engine's per-node ``ground_stiffness`` and
``viscous``, given as (N,): the same on every component, which changes nothing as
nothing moves off the axis, and runs the step 40 % faster than (N, 3) with
zeros). Toe, Lysmer's analog (Lysmer & Richart 1966): a spring
``4 G R / (1 - nu)`` and a dashpot ``3.4 R^2 rho Vs / (1 - nu)`` on the toe node,
of the deepest layer for ``toe="soil"`` (nothing without soil) or of
``piles.ROCK`` for ``toe="rock"``; ``toe="free"``: none. A free rod (``soil=[]``
and no rock toe) leaves these terms out of the compiled step (they cost 40 % of
it); ``with_params(soil=[...])`` on it raises: build it with soil.

Hammer. A ``half_sine`` load on the head node along -z, ``peak_force`` for
``pulse_width`` (``params["hammer"]``). ``dshaft.run`` records the head node's
velocity and acceleration (``(n_samples, 1, 3)``, z up) and the hammer force
(``(n_samples,)``) without being asked, at most ``PileModel.samples`` (4000)
samples unless ``sample_every`` (steps) says otherwise.

Time step. Leapfrog on a uniform chain is exact at Courant number 1 and its
dispersion falls as ``1 - nu^2``; the default ``SAFETY`` (0.95 of the critical
step, a Courant number of 0.93 after the Lanczos estimate's 2 % margin) was chosen
from the head-velocity error against the exact solution (``dshaft bench``'s
``pile_1d`` rows): the error at the kinks of the half-sine's wave fronts grows as
``(1 - nu^2)^(1/3)``; at 400 segments it is 1.5 % at 0.95, 2.0 % at 0.8 and 2.7 %
at the engine's default 0.1 (which also takes ten times the steps). A
dashpot on the toe node lowers the stable step by Belytschko's factor, which the
engine's estimate leaves out: with a soil or rock toe the default is reduced by
the factor for a bound on the toe's damping ratio (``Pile1DModel.safety``; an
explicit step on a rock toe at 0.95 blows up).

The pulse must be resolved: at least ``MIN_SEGMENTS_PER_WAVELENGTH`` (10)
segments per ``c T`` (bar speed x pulse width), the shortest wavelength the
half-sine carries much energy at; fewer raise (at build and at each run).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from dshaft import checks, lattice
from dshaft._util import concrete as concrete_value
from dshaft.errors import InputError
from dshaft.mechanics.config import Load, MechConfig, initial_state
from dshaft.mechanics.terms import scene_params
from dshaft.scene import Scene, StaticArrays
from dshaft.scenes import piles
from dshaft.scenes.piles import Material, PileModel, SoilLayer
from dshaft.scenes.simple import _args, _count

# Segments per pulse length c T: fewer, and the chain's dispersion delays and
# rings the echoes by more than about 1 %.
MIN_SEGMENTS_PER_WAVELENGTH = 10.0
# Default fraction of the critical time step (module docstring).
SAFETY = 0.95
# Bounds on the damping ratio of the fastest mode that the toe's dashpot gives,
# ``zeta = c_toe / (2 rho_c c_c A0)`` (independent of dz): 0.15 covers soils to
# rho Vs / (1 - nu) = 2.7e6 kg/m^2/s (Vs ~ 900 m/s), 0.45 the rock under concrete of
# impedance rho c down to 6e6. The engine's critical step leaves per-node dashpots
# out, so the default safety makes room for Belytschko's sqrt(1 + zeta^2) - zeta.
TOE_DAMPING_BOUND = {"free": 0.0, "soil": 0.15, "rock": 0.45}
# Novak's shaft spring per unit length over G, and Lysmer's toe dashpot factor.
SHAFT_SPRING = 2.75
LYSMER_DASHPOT = 3.4
# Kinds whose lost area is filled, and their default fill ("soil": the layers).
FILLED = {"neck": "soil", "inclusion": "soil", "soft_toe": "debris"}
# Within this of an end (m), a defect's edge there is moved past it.
END_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class Pile1DModel(StaticArrays, PileModel):
    """The static half of a ``pile_1d`` scene (``MechConfig.model``): the rod's
    discretisation and the map from ``scene.params`` to the engine's arrays."""

    n_segments: int = 2
    foundation: bool = True  # the soil's springs and dashpots are compiled in
    receivers = (("velocity", (0,)), ("acceleration", (0,)), ("force", ("load", 0)))

    @property
    def safety(self) -> float:
        """The default fraction of the critical step: ``SAFETY``, less Belytschko's
        factor for the toe's dashpot (``TOE_DAMPING_BOUND``)."""
        zeta = TOE_DAMPING_BOUND[self.toe]
        return SAFETY * (math.sqrt(1.0 + zeta**2) - zeta)

    @property
    def segment(self) -> float:
        """The segment length dz, m."""
        return self.length / self.n_segments

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def area(self) -> float:
        """The nominal section A0, m^2."""
        return math.pi * self.radius**2

    def node_depths(self) -> np.ndarray:
        return self.segment * np.arange(self.n_segments + 1)

    def bond_depths(self) -> np.ndarray:
        return self.segment * (np.arange(self.n_segments) + 0.5)

    def tributary(self) -> np.ndarray:
        """(N,) the rod length each node stands for, m (half a segment at the ends)."""
        out = np.full(self.n_segments + 1, self.segment)
        out[[0, -1]] *= 0.5
        return out

    # --- params -> engine ---------------------------------------------------------

    def engine_params(self, params) -> dict:
        """The engine's params (module docstring): ``mass`` (N,), ``kn`` (B,), no
        bond dashpots, ``ground_stiffness`` and ``viscous`` (N,) and the hammer's
        load (the driver casts them to the run's dtype)."""
        check_pulse(self, params)
        dz = self.segment
        ea_bond, _ = self.section(params, self.bond_depths())
        _, rho_a = self.section(params, self.node_depths())
        kn = ea_bond / dz * self.crack_factor(params, self.bond_depths())
        hammer = params["hammer"]
        out = scene_params(damping=0.0)
        out.update(mass=rho_a * jnp.asarray(self.tributary()), kn=kn,
                   loads=[{"amplitude": hammer["peak_force"],
                           "duration": hammer["pulse_width"]}])
        if self.foundation:
            out["ground_stiffness"], out["viscous"] = self.soil_terms(params)
        elif params["soil"]:
            raise InputError(
                "soil: this pile_1d was built as a free rod (soil=[], toe "
                f"{self.toe!r}), so the soil's springs and dashpots are not compiled "
                "in; build it with soil=[...] to add soil")
        return out

    def _edges(self, defect):
        """(top, thickness) of a defect's band, an edge at either end moved past it."""
        w = 0.25 * self.segment
        top, bottom = defect["top"], defect["top"] + defect["thickness"]
        top = jnp.where(top <= END_TOLERANCE, top - 8.0 * w, top)
        bottom = jnp.where(bottom >= self.length - END_TOLERANCE, bottom + 8.0 * w,
                           bottom)
        return top, bottom - top

    def band(self, defect, depth):
        top, thickness = self._edges(defect)
        return piles.band(jnp.asarray(depth), top, thickness, 0.25 * self.segment)

    def section(self, params, depth):
        """(E A N, rho A kg/m) of the section at ``depth`` (m, an array)."""
        c = params["concrete"]
        share = jnp.ones_like(jnp.asarray(depth, float))  # concrete over A0
        ea, rho_a = 0.0, 0.0
        for kind, fill, d in zip(self.kinds, self.fills, params["defects"]):
            if kind == "crack":
                continue
            lost = (d["area_ratio"] - 1.0) * self.band(d, depth)
            share = share + lost
            material = fill_material(self, kind, fill, params, depth)
            if material is not None:
                ea = ea - lost * material[0]
                rho_a = rho_a - lost * material[1]
        ea = self.area * (ea + c["youngs"] * share)
        rho_a = self.area * (rho_a + c["density"] * share)
        return ea, rho_a

    # --- what a static load test needs (``dshaft.scenes.load_test``) ----------------

    def head_nodes(self) -> np.ndarray:
        return np.array([0])

    def support(self) -> np.ndarray:
        """(N,) bool: the nodes a static test holds: the toe node of a rod with
        nothing under it or around it (no soil and no rock toe), none otherwise
        (its soil and toe springs carry it)."""
        held = np.zeros(self.n_segments + 1, bool)
        held[-1] = not self.foundation
        return held

    def concrete_area(self, params) -> float:
        """The smallest concrete section along the rod, m^2: ``A0`` times the
        lowest concrete share of the section over the nodes (defects included)."""
        depth = jnp.asarray(self.node_depths())
        share = jnp.ones_like(depth)
        for kind, d in zip(self.kinds, params["defects"]):
            if kind != "crack":
                share = share + (d["area_ratio"] - 1.0) * self.band(d, depth)
        return float(self.area * jnp.min(share))

    def crack_factor(self, params, depth):
        """(B,) the share of their stiffness the bonds at ``depth`` keep."""
        factor = jnp.ones_like(jnp.asarray(depth, float))
        for kind, d in zip(self.kinds, params["defects"]):
            if kind == "crack":
                factor = factor * (1.0 - (1.0 - d["area_ratio"]) * self.band(d, depth))
        return factor

    def soil_terms(self, params):
        """((N,) spring N/m, (N,) dashpot N s/m): the shaft's soil on each node and
        the toe's on the last (module docstring)."""
        n = self.n_segments + 1
        spring, dashpot = jnp.zeros(n), jnp.zeros(n)
        layers = params["soil"]
        if layers:
            depth = jnp.asarray(self.node_depths())
            weights = piles.layer_weights(depth, layers, 0.25 * self.segment)
            g = sum(w * s["density"] * s["shear_wave_speed"] ** 2
                    for w, s in zip(weights, layers))
            impedance = sum(w * s["density"] * s["shear_wave_speed"]
                            for w, s in zip(weights, layers))
            length = jnp.asarray(self.tributary())
            spring = SHAFT_SPRING * g * length
            dashpot = 2.0 * math.pi * self.radius * impedance * length
        below = {"soil": layers[-1] if layers else None, "rock": piles.ROCK,
                 "free": None}[self.toe]
        if below is not None:
            k_toe, c_toe = lysmer_toe(below, self.radius)
            spring = spring.at[-1].add(k_toe)
            dashpot = dashpot.at[-1].add(c_toe)
        return spring, dashpot


def lysmer_toe(layer, radius: float):
    """(spring N/m, dashpot N s/m) of a rigid disc of ``radius`` on an elastic half
    space, Lysmer's analog: ``4 G R / (1 - nu)``, ``3.4 R^2 rho Vs / (1 - nu)``."""
    rho, vs, nu = layer["density"], layer["shear_wave_speed"], layer["poisson"]
    g = rho * vs**2
    return (4.0 * g * radius / (1.0 - nu),
            LYSMER_DASHPOT * radius**2 * rho * vs / (1.0 - nu))


def fill_material(model, kind, fill, params, depth):
    """(E Pa, rho kg/m^3) of what fills a defect's lost area at ``depth``, or None
    (a bulge, a void, a crack; or the soil where there is none)."""
    check_fill(kind, fill)
    if kind not in FILLED:
        return None
    if fill is not None:
        return fill.youngs, fill.density
    if FILLED[kind] == "debris":
        return piles.DEBRIS["youngs"], piles.DEBRIS["density"]
    layers = params["soil"]
    if not layers:
        return None
    weights = piles.layer_weights(jnp.asarray(depth), layers, 0.25 * model.segment)
    return (sum(w * piles.soil_youngs(s) for w, s in zip(weights, layers)),
            sum(w * s["density"] for w, s in zip(weights, layers)))


def check_fill(kind: str, fill) -> None:
    """InputError for a material given to a defect that has no fill."""
    if kind not in FILLED and fill is not None:
        raise InputError(f"a {kind} takes no material (it is empty space or added "
                         f"concrete, or weakened bonds): got material={fill!r}")


def check_pulse(model: Pile1DModel, params) -> None:
    """InputError when the pulse has fewer than ``MIN_SEGMENTS_PER_WAVELENGTH``
    segments per pulse length (on concrete values; nothing to check under jit)."""
    hammer = params["hammer"]
    missing = [k for k in ("pulse_width", "peak_force") if k not in hammer]
    if missing:
        raise InputError(f"hammer={hammer!r} lacks {', '.join(missing)}: "
                         "with_params(hammer=...) takes both pulse_width (s) and "
                         "peak_force (N), or a dshaft.Hammer")
    c = params["concrete"]
    values = [concrete_value(v)
              for v in (c["youngs"], c["density"], hammer["pulse_width"])]
    if any(v is None for v in values):
        return
    youngs, density, width = (float(v) for v in values)
    speed = math.sqrt(youngs / density)
    per_wave = speed * width / model.segment
    if per_wave < MIN_SEGMENTS_PER_WAVELENGTH:
        need = math.ceil(MIN_SEGMENTS_PER_WAVELENGTH * model.length / (speed * width))
        raise InputError(
            f"hammer.pulse_width={width:.4g} s spans {per_wave:.1f} segments of "
            f"{model.segment:.4g} m at the bar speed {speed:.0f} m/s; at least "
            f"{MIN_SEGMENTS_PER_WAVELENGTH:.0f} segments per pulse length c T are "
            f"needed: use n_segments >= {need}, or pulse_width >= "
            f"{MIN_SEGMENTS_PER_WAVELENGTH * model.segment / speed:.3g} s")


# --- the builder ------------------------------------------------------------------------


def pile_1d(length: float = 10.0, diameter: float = 0.6, n_segments: int = 200,
            concrete=None, soil=None, defects=(), toe: str = "soil",
            hammer=None) -> Scene:
    """A sonic-echo test on a 1-D rod, ready for ``dshaft.run(scene, duration=...)``
    (see the module docstring).

    length, diameter: m. n_segments: integer >= 2. concrete: ``dshaft.Material``
    (default 40 GPa, 0.2, 2400 kg/m^3; the Poisson ratio plays no part in 1-D).
    soil: a list of ``dshaft.SoilLayer`` (depths below the head; default one layer
    of Vs = 200 m/s), or [] for a free rod. defects: ``dshaft.Defect`` list. toe:
    "soil", "rock" or "free". hammer: ``dshaft.Hammer`` (default a 0.5 ms, 1 kN
    blow; its radius and position play no part in 1-D). Records may be dicts.
    """
    checks.scalars(length=length, diameter=diameter)
    checks.positive("length", length, "m")
    checks.positive("diameter", diameter, "m")
    n_segments = _count("n_segments", n_segments, 2)
    checks.choice("toe", toe, piles.TOES)
    concrete = piles.as_material(Material(40e9, 0.2, 2400.0) if concrete is None
                                 else concrete, "concrete")
    if soil is None:
        soil = [SoilLayer(0.0, float(length), 200.0, 1900.0, 0.3)]
    layers = piles.soil_layers(soil, length)
    records = piles.defect_records(defects, length)
    hammer = piles.hammer_record(hammer)
    model = Pile1DModel(
        length=float(length), diameter=float(diameter), n_segments=n_segments,
        kinds=tuple(d.kind for d in records), fills=tuple(d.material for d in records),
        sided=tuple(d.angle is not None for d in records), toe=toe,
        foundation=bool(layers) or toe == "rock")
    for d in records:
        check_fill(d.kind, d.material)
    params = {
        "concrete": concrete.as_params(),
        "soil": [s.as_params() for s in layers],
        "defects": [d.as_params() for d in records],
        "hammer": hammer.as_params(),
    }
    check_pulse(model, params)
    lat = lattice.chain(n_segments + 1, model.segment)
    flip = np.array([1.0, 1.0, -1.0])  # the chain grows down from the head
    n = lat.n_nodes
    config = MechConfig(
        builder="pile_1d",
        builder_args=_args(length=length, diameter=diameter, n_segments=n_segments,
                           concrete=concrete, soil=layers, defects=records, toe=toe,
                           hammer=hammer),
        reference=lat.position * flip, radius=np.full(n, 0.5 * model.segment),
        fixed=np.zeros(n, bool), bond_i=lat.bond_i, bond_j=lat.bond_j,
        bond_vector=lat.bond_vector * flip, dashpots=False,
        loads=(Load("half_sine", np.array([0]), np.array([0.0, 0.0, -1.0])),),
        viscous=model.foundation, ground=model.foundation, lattice_spacing=float(model.segment), model=model)
    return Scene(config, params, initial_state(n, lat.n_bonds))
