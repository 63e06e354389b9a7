"""``shaft_wave``: a concrete shaft in layered soil on one FCC lattice, struck by a
hammer on its head and recorded by sensors there (sonic echo, impulse response).

Geometry. A "100" FCC lattice of neighbour spacing ``d`` with z along the shaft's
axis (layers ``u = d / sqrt 2`` apart). The head's node layer is at z = 0 and the
shaft has ``round(length / u) + 1`` layers, so its lattice length, head node to toe
node, is the nominal length to within half a layer (``model.lattice_length``);
depths (of layers, defects, the toe) are metres below the head. The shaft is the
staircase of nodes within ``diameter / 2`` of the axis; the soil fills a square box
``extent`` beyond the shaft surface on every side and ``depth_below_toe`` below the
toe, its surface ``stickup`` below the head.

Materials. Each node is a mix of materials (concrete, the soil at its depth, what
fills a defect, void), by smooth fractions (``dshaft.scenes.piles``); its mass is
``rho V`` (``V = d^3 / sqrt 2``) of the mix times its share of its 8 bonds with a z
component (a node on a free face stands for the part of its cell inside the body,
so the mass per layer matches the stiffness across every horizontal cut: a free
section's bar speed is then the bulk's, up to ``section_factor``), and its bond
stiffness the mix's. A
bond's stiffness is the series value of its two half-bonds, ``2 k_i k_j / (k_i +
k_j)``. Micro-parameters come from the lattice's closed-form elastic constants
(``piles.concrete_stiffness``, ``piles.soil_stiffness``): a central-force FCC
lattice whose in-plane bonds are ``(1 - nu) / (2 nu)`` times stiffer than the bonds
with a z component has Young's modulus ``E`` and Poisson ratio ``nu`` for stress
along z. For concrete this matches ``E`` and ``nu`` along the shaft (the bar speed
``sqrt(E / rho)``, and the lateral inertia behind a short pulse's dispersion); for
soil the shear modulus in vertical planes (the shear waves the shaft radiates,
``C44 = rho Vs^2``) and ``nu``. What the lattice cannot reach, being a Cauchy solid
(``C12 = C66``, ``C13 = C44``): the P-wave modulus (for concrete ``C33 = E/(1 - nu)``
against the continuum's ``E (1 - nu)/((1 + nu)(1 - 2 nu))``, +13 % at nu = 0.2; for
soil ``C33 = 2 G``, so its vertical P-wave speed is ``sqrt 2 Vs`` whatever nu) and
the concrete's shear modulus (``C44 = E (2 r + 1)/(4 r)`` instead of ``E/(2(1 +
nu))``). Poisson ratios outside ``piles.POISSON_RANGE`` raise.

Boundaries. The soil's outer and bottom faces absorb by Lysmer dashpots on the
outermost node layer: normal ``A sqrt(rho C_nn)``, tangential ``A sqrt(rho C_tt)``
with the lattice's own moduli for that face and direction, ``A = d^2`` per face
node. At normal incidence they reflect 1.7-2.3 % of a 1 ms pulse at 8-11 lattice
points per wavelength (``dshaft validate``'s ``shaft_wave_boundary_reflection``).
Optionally (``absorbing=`` a thickness) a graded viscous layer in front of them:
mass-proportional damping rising as the square of the depth into the layer, to
attenuate a wave crossing it twice by ``exp(-2 alpha L / (3 c))`` = 0.8. It is off
by default because it reflects more than it absorbs at these wavelengths: a layer
one wavelength thick raised the normal-incidence reflection to 2.6-2.8 %, and
stronger or thicker layers (mass-proportional damping is strongest at the low
frequencies a pulse is made of) to 5-10 %. The ground surface and the head are
free.

Hammer and sensors. A half-sine force of ``hammer.peak_force`` (N) for
``hammer.pulse_width`` (s), downwards, spread evenly over the head nodes within
``hammer.radius`` of ``hammer.position``. Each sensor ``(r, angle)`` (m, degrees
from +x) records the head node nearest to it; ``dshaft.run`` records their velocity
and acceleration and the hammer force without being asked.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from dshaft import checks, lattice
from dshaft.errors import InputError
from dshaft.mechanics.config import Load, MechConfig, initial_state
from dshaft.mechanics.terms import scene_params
from dshaft.scene import Scene, StaticArrays
from dshaft.scenes import piles
from dshaft.scenes.piles import Material, PileModel, SoilLayer

# The fewest lattice spacings per wavelength (bar speed x pulse width) in the
# concrete; below it the lattice's dispersion shifts the echoes by more than 1 %.
MIN_POINTS_PER_WAVELENGTH = 10.0
# Fewer points than this per soil shear wavelength: a warning (the soil's
# short waves carry energy away; under-resolved, they do so too slowly).
SOIL_POINTS_PER_WAVELENGTH = 4.0
# The graded layer's target attenuation over a round trip.
ABSORBING_ATTENUATION = 0.8
# Default fraction of the critical step: the bonded lattice is linear and leapfrog
# is stable to 1; ``dshaft bench``'s shaft rows show the echo times against dt.
SAFETY = 0.5


class AccuracyWarning(UserWarning):
    """A scene resolves part of its physics coarsely (named in the message)."""


@dataclasses.dataclass(frozen=True, eq=False)
class ShaftModel(StaticArrays, PileModel):
    """The static geometry of a shaft-in-soil scene and the map from its params to
    the engine's (``engine_params``). Node arrays are (N,), bond arrays (B,)."""

    spacing: float = 0.05
    radius: float = 0.3
    stickup: float = 0.0
    node_volume: float = 0.0
    depth: np.ndarray = None  # m below the head surface
    x: np.ndarray = None
    y: np.ndarray = None
    shaft: np.ndarray = None  # 1.0 for nominal concrete nodes
    below_toe: np.ndarray = None  # 1.0 for nodes under the toe's footprint
    mass_fraction: np.ndarray = None  # share of its 8 bonds with a z component present
    absorbing: np.ndarray = None  # (N,) 0..1 depth into the graded layer
    faces: np.ndarray = None  # (N, 3) 1.0 where the node is on an outer face normal to axis k
    bond_i: np.ndarray = None
    bond_j: np.ndarray = None
    bond_axial: np.ndarray = None  # 1.0 for bonds with a z component
    bond_depth: np.ndarray = None
    bond_shaft: np.ndarray = None  # 1.0 for bonds between two nominal concrete nodes
    absorbing_thickness: float = 0.0
    has_soil: bool = True
    sensor_nodes: tuple = ()
    hammer_nodes: int = 0
    lattice_length: float = 0.0
    section: float = 1.0  # ``section_factor`` of the concrete's stiffness
    safety = SAFETY

    def update(self, updates: dict):
        model, updates = super().update(updates)
        if "soil" in updates:
            self._check_soil(updates["soil"])
        if "concrete" in updates:
            model = dataclasses.replace(model, section=section_factor(
                self.radius, self.spacing, float(updates["concrete"]["poisson"])))
        return model, updates

    def _check_soil(self, layers):
        """New soil layers (params' dicts), checked as the builder checks them; the
        soil's nodes are static, so a free shaft cannot gain soil nor lose it."""
        if bool(layers) != self.has_soil:
            raise InputError(
                "soil: this shaft was built without soil (soil=[]): build it with "
                "soil=[...] to add soil" if not self.has_soil else
                "soil=[]: this shaft was built in soil, whose nodes stay: give at "
                "least one layer, or build it with soil=[] for a free shaft")
        if layers and abs(float(layers[0]["top"]) - self.stickup) > 1e-9:
            raise InputError(f"the first soil layer's top={float(layers[0]['top'])!r} m "
                             f"must be the ground surface, stickup={self.stickup!r} m "
                             "below the head")

    @property
    def receivers(self) -> tuple:
        nodes = tuple(int(i) for i in self.sensor_nodes)
        return (("velocity", nodes), ("acceleration", nodes), ("force", ("load", 0)))

    @property
    def material(self) -> np.ndarray:
        """(N,) int per node: 0 concrete, 1 soil (nominal; defects are fractions)."""
        return np.where(self.shaft > 0.5, 0, 1).astype(np.int32)

    @property
    def layer_width(self) -> float:
        return self.spacing / math.sqrt(2.0)

    # --- what a static load test needs (``dshaft.scenes.load_test``) ----------------

    def head_nodes(self) -> np.ndarray:
        """The concrete nodes of the head layer (depth 0)."""
        return _head_nodes(self)

    def support(self) -> np.ndarray:
        """(N,) bool: the nodes a static test holds. In soil, the soil box's outer
        and bottom faces (a rigid far field); without soil, the toe layer (the
        shaft standing on a rigid, rough base: end bearing on rock)."""
        if self.has_soil:
            return np.asarray(self.faces).max(axis=1) > 0.5
        return np.abs(self.depth - self.lattice_length) < 0.5 * self.layer_width

    def concrete_area(self, params) -> float:
        """The smallest concrete section along the shaft, m^2: the nominal
        ``pi D^2 / 4`` times the lowest ratio, over the shaft's layers, of a
        layer's concrete (the smooth fractions, defects included; each node
        counted by its ``mass_fraction``) to the sound layer's."""
        phi_c = np.asarray(self.fractions(params)[0][0])
        layer = np.rint(self.depth / self.layer_width).astype(np.int64)
        inside = (self.depth <= self.lattice_length + 1e-9 * self.spacing) & (
            layer >= 0)
        weight = np.where(inside, self.mass_fraction, 0.0)
        count = int(layer[inside].max()) + 1
        concrete = np.bincount(layer[inside], (weight * phi_c)[inside], count)
        sound = np.bincount(layer[inside], (weight * self.shaft)[inside], count)
        return float(0.25 * math.pi * self.diameter**2 * np.min(concrete / sound))

    # --- params -> engine ---------------------------------------------------------

    def fractions(self, params) -> list:
        """[(fraction (N,), (k_axial, k_inplane, density))] over the materials at
        each node; the fractions sum to one."""
        d, R = self.spacing, self.radius
        wz, wr = 0.25 * self.layer_width, 0.25 * d
        depth = jnp.asarray(self.depth)
        r = jnp.sqrt(jnp.asarray(self.x) ** 2 + jnp.asarray(self.y) ** 2)
        shaft = jnp.asarray(self.shaft)
        concrete = params["concrete"]
        kc = piles.concrete_stiffness(concrete, d)
        c_props = (self.section * kc[0], self.section * kc[1], concrete["density"])
        void = self._void(params)
        phi_c = shaft
        fills = []  # (fraction, props)
        for kind, fill, sided, dp in zip(self.kinds, self.fills, self.sided,
                                         params["defects"]):
            b = piles.band(depth, dp["top"], dp["thickness"], wz)
            ar = dp["area_ratio"]
            if kind == "crack":
                continue
            if kind == "bulge":
                grow = b * piles.sigmoid((R * jnp.sqrt(ar) - r) / wr) * (1.0 - shaft)
                phi_c = phi_c + grow
                continue
            if kind == "soft_toe":
                lost = b * (1.0 - ar) * shaft
                props = _props(fill or Material(**piles.DEBRIS), d)
            elif kind == "neck" or (kind == "void" and not sided):
                inner = R * jnp.sqrt(ar if kind == "neck" else 1.0 - ar)
                cut = (piles.sigmoid((r - inner) / wr) if kind == "neck"
                       else piles.sigmoid((inner - r) / wr))
                lost = b * cut * shaft
                props = void if kind == "void" else (
                    _props(fill, d) if fill is not None else None)
            else:  # a one-sided inclusion or void: a circular segment at angle
                theta = jnp.deg2rad(dp["angle"])
                p = jnp.asarray(self.x) * jnp.cos(theta) + jnp.asarray(self.y) * jnp.sin(theta)
                h = _segment_offset(1.0 - ar, R)
                lost = b * piles.sigmoid((p - h) / wr) * shaft
                props = void if kind == "void" else (
                    _props(fill, d) if fill is not None else None)
            phi_c = phi_c - lost
            if props is not None:
                fills.append((lost, props))
        phi_c = jnp.clip(phi_c, 0.0, 1.0)
        rows = [(phi_c, c_props)] + fills
        taken = phi_c + sum(f for f, _ in fills)
        soil_fraction = jnp.clip(1.0 - taken, 0.0, 1.0)
        for weight, props in self._soil(params, depth):
            rows.append((soil_fraction * weight, props))
        return rows

    def _soil(self, params, depth):
        """[(weight (N,), props)] of the soil layers (and the rock or void under
        the toe) at each node."""
        if not self.has_soil:
            # Nodes outside the concrete (a neck, a bulge's envelope) are void.
            return [(jnp.ones_like(depth), self._void(params))]
        d = self.spacing
        layers = params["soil"]
        weights = piles.layer_weights(depth, layers, 0.25 * self.layer_width)
        rows = [(w, _soil_props(layer, d)) for w, layer in zip(weights, layers)]
        if self.toe == "soil":
            return rows
        under = piles.sigmoid((depth - self.lattice_length) / (0.25 * self.layer_width))
        under = under * (1.0 if self.toe == "rock" else jnp.asarray(self.below_toe))
        rows = [(w * (1.0 - under), p) for w, p in rows]
        if self.toe == "rock":
            rock = {k: jnp.asarray(v) for k, v in piles.ROCK.items()}
            rows.append((under, _soil_props(rock, d)))
        else:  # free: void under the toe's footprint
            rows.append((under, self._void(params)))
        return rows

    def _void(self, params):
        """(k_axial, k_inplane, density) of void: the concrete's at
        ``piles.VOID_FRACTION``."""
        kc = piles.concrete_stiffness(params["concrete"], self.spacing)
        f = piles.VOID_FRACTION
        return (f * kc[0], f * kc[1], f * params["concrete"]["density"])

    def node_fields(self, params):
        """(k_axial, k_inplane, density) per node, (N,) each."""
        rows = self.fractions(params)
        return tuple(sum(f * p[k] for f, p in rows) for k in range(3))

    def engine_params(self, params) -> dict:
        k_ax, k_in, rho = self.node_fields(params)
        i, j = self.bond_i, self.bond_j
        axial = jnp.asarray(self.bond_axial)
        k_node_i = jnp.where(axial > 0, k_ax[i], k_in[i])
        k_node_j = jnp.where(axial > 0, k_ax[j], k_in[j])
        kn = 2.0 * k_node_i * k_node_j / (k_node_i + k_node_j)
        for kind, dp in zip(self.kinds, params["defects"]):
            if kind == "crack":
                hit = piles.band(jnp.asarray(self.bond_depth), dp["top"], dp["thickness"],
                                 0.25 * self.layer_width)
                kn = kn * (1.0 - (1.0 - dp["area_ratio"]) * hit * axial
                           * jnp.asarray(self.bond_shaft))
        mass = rho * self.node_volume * jnp.asarray(self.mass_fraction)
        out = scene_params()
        out.update(mass=mass, kn=kn, damping=params["damping"])
        if self.has_soil:
            out["viscous"] = self._absorbing(mass, k_ax, k_in, rho)
        hammer = params["hammer"]
        out["loads"] = [{"amplitude": hammer["peak_force"] / self.hammer_nodes,
                         "duration": hammer["pulse_width"]}]
        return out

    def _absorbing(self, mass, k_ax, k_in, rho):
        """(N, 3) viscous coefficients, N s/m: the graded layer and the Lysmer
        dashpots (module docstring)."""
        u = 1.0 / (math.sqrt(2.0) * self.spacing)
        c33, c44, c11, c66 = 2.0 * u * k_ax, u * k_ax, u * (k_ax + k_in), u * k_in
        vp = jnp.sqrt(jnp.maximum(c11, c33) / rho)
        alpha = 3.0 * vp * math.log(1.0 / ABSORBING_ATTENUATION) / (
            2.0 * max(self.absorbing_thickness, 1e-300))
        graded = (mass * alpha * jnp.asarray(self.absorbing) ** 2
                  if self.absorbing_thickness > 0 else 0.0 * mass)
        area = self.spacing**2
        faces = jnp.asarray(self.faces)
        lysmer = [area * jnp.sqrt(rho * c) for c in (c11, c66, c44, c33)]
        normal_x, shear_h, shear_v, normal_z = lysmer
        # Face normal x: (C11, C66, C44) on (x, y, z); normal y: (C66, C11, C44);
        # normal z (the bottom): (C44, C44, C33).
        cx = faces[:, 0] * normal_x + faces[:, 1] * shear_h + faces[:, 2] * shear_v
        cy = faces[:, 0] * shear_h + faces[:, 1] * normal_x + faces[:, 2] * shear_v
        cz = faces[:, 0] * shear_v + faces[:, 1] * shear_v + faces[:, 2] * normal_z
        return graded[:, None] + jnp.stack([cx, cy, cz], axis=1)


def mass_fraction(lat, axis: int = 2) -> np.ndarray:
    """(N,) each node's share of its 8 bonds with a component along ``axis`` that
    exist: the factor on ``rho V`` that makes a free face's node stand for the part
    of its cell inside the body (module docstring)."""
    along = np.abs(lat.bond_vector[:, axis]) > 1e-9 * lat.spacing
    ends = np.concatenate([lat.bond_i[along], lat.bond_j[along]])
    return np.bincount(ends, minlength=lat.n_nodes) / 8.0


def section_factor(radius: float, spacing: float, poisson: float,
                   tol: float = 1e-10) -> float:
    """The factor on the concrete's bond stiffness that makes the long-wave bar
    speed of this staircase section exactly ``sqrt(E / rho)``.

    A free section's corner nodes are not in equilibrium under the homogeneous
    uniaxial stress (flat faces are), so a section ``D/d`` spacings across is
    softer than the bulk by about ``0.15 d/R`` (3.9 % at D/d = 8). The factor is
    the bulk's axial stiffness over this section's, from the section's exact
    static response: a slice one cubic cell tall, periodic along z, under a unit
    axial strain, its lateral and fluctuating displacements relaxed (conjugate
    gradients on the linearised bond energy); its mass per length is the bulk's.
    """
    ratio = radius / spacing
    if ratio > _SECTION_SOLVED:
        # The excess falls as d/R (0.158, 0.158, 0.144 x d/R at R/d = 4, 8, 12);
        # beyond 24 spacings its solve costs minutes: scale the last solved one.
        excess = _section_factor(_SECTION_SOLVED, round(float(poisson), 12), tol) - 1.0
        return 1.0 + excess * _SECTION_SOLVED / ratio
    return _section_factor(round(ratio, 9), round(float(poisson), 12), tol)


_SECTION_SOLVED = 24.0


@functools.lru_cache(maxsize=16)
def _section_factor(radius_over_d: float, poisson: float, tol: float) -> float:
    d = 1.0
    unit = d / math.sqrt(2.0)
    n = int(math.ceil(2 * radius_over_d / (2 * unit))) + 2
    lat = lattice.fcc_box((2 * n, 2 * n, 2), d, "100", (False, False, True))
    lat = lat.translated(-np.array([2 * n, 2 * n - 1, 0.0]) * unit)
    lat = lat.subset(np.hypot(lat.position[:, 0], lat.position[:, 1])
                     <= radius_over_d + 1e-9)
    vec = lat.bond_vector
    unit_vec = vec / d
    axial = np.abs(unit_vec[:, 2]) > 1e-9
    k = np.where(axial, 1.0, piles.stiffness_ratio(poisson))
    i, j, m = lat.bond_i, lat.bond_j, lat.n_nodes
    # Bond stretch n.(w_j - w_i) + eps d n_z^2 for a unit axial strain eps.
    affine = d * unit_vec[:, 2] ** 2

    def scatter(f):
        return np.stack([np.bincount(j, f[:, c], m) - np.bincount(i, f[:, c], m)
                         for c in range(3)], axis=1)

    def apply(w):
        stretch = np.sum(unit_vec * (w[j] - w[i]), axis=1)
        return scatter((k * stretch)[:, None] * unit_vec)

    b = -scatter((k * affine)[:, None] * unit_vec)
    w = np.zeros((m, 3))
    res = b - apply(w)
    p = res.copy()
    rr = np.sum(res * res)
    for _ in range(20 * m):
        if rr <= tol**2 * np.sum(b * b):
            break
        ap = apply(p)
        alpha = rr / np.sum(p * ap)
        w += alpha * p
        res -= alpha * ap
        rr_new = np.sum(res * res)
        p = res + (rr_new / rr) * p
        rr = rr_new
    stretch = np.sum(unit_vec * (w[j] - w[i]), axis=1) + affine
    stiffness = np.sum(k * stretch**2)  # W'' of the slice
    # The bulk at the scene's node masses (``mass_fraction``: a node's share of its
    # 8 bonds with a z component) stores W'' = E_z V sum(fraction), with
    # E_z = 4 u k r / (2 r + 1) for k = 1 and V = d^3 / sqrt 2.
    fraction = mass_fraction(lat)
    r = piles.stiffness_ratio(poisson)
    e_z = 4.0 * r / (2.0 * r + 1.0) / (math.sqrt(2.0) * d)
    bulk = e_z * d**3 / math.sqrt(2.0) * fraction.sum()
    return float(bulk / stiffness)


def _props(material: Material, spacing: float):
    k = piles.concrete_stiffness(material.as_params(), spacing)
    return (k[0], k[1], material.density)


def _soil_props(layer, spacing: float):
    k = piles.soil_stiffness(layer, spacing)
    return (k[0], k[1], layer["density"])


def _segment_offset(fraction, radius, iterations: int = 30):
    """The distance ``h`` from the centre of a circle of ``radius`` to the chord
    that cuts off a segment of ``fraction`` of its area (bisection on
    ``(acos(t) - t sqrt(1 - t^2)) / pi = fraction``, ``t = h / R``; differentiable
    through the iterations' last midpoint by one Newton correction)."""
    lo, hi = -jnp.ones_like(fraction), jnp.ones_like(fraction)

    def area(t):
        return (jnp.arccos(t) - t * jnp.sqrt(1.0 - t * t)) / jnp.pi

    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        big = area(mid) > jax.lax.stop_gradient(fraction)
        lo, hi = jnp.where(big, mid, lo), jnp.where(big, hi, mid)
    t = jax.lax.stop_gradient(0.5 * (lo + hi))
    # One Newton step from the converged point carries the derivative:
    # d area / dt = -2 sqrt(1 - t^2) / pi.
    t = t + (area(t) - fraction) / (2.0 * jnp.sqrt(1.0 - t * t) / jnp.pi)
    return t * radius


# --- the builder ------------------------------------------------------------------------


def shaft_wave(length: float = 10.0, diameter: float = 0.6, spacing: float = 0.05,
               concrete=None, soil=None, defects=(), toe: str = "soil", hammer=None,
               sensors=((0.0, 0.0),), extent: float | None = None,
               depth_below_toe: float | None = None, stickup: float = 0.0,
               absorbing: float | None = None, damping: float = 0.0) -> Scene:
    """A shaft in soil on one FCC lattice, ready for ``dshaft.run(scene,
    duration=...)`` (see the module docstring).

    length, diameter, spacing: m. concrete: ``dshaft.Material`` (default 40 GPa,
    0.2, 2400 kg/m^3). soil: a list of ``dshaft.SoilLayer`` (depths below the head;
    the first starting at the ground, ``stickup`` below the head; default one layer
    of Vs = 200 m/s), or [] for the shaft alone. defects: ``dshaft.Defect`` list.
    toe: "soil", "rock" or "free". hammer: ``dshaft.Hammer`` (default a 0.5 ms,
    1 kN blow at the centre). sensors: (r, angle) on the head, m and degrees.
    extent, depth_below_toe: soil beyond the shaft's surface and below its toe, m
    (default the larger of the diameter and 10 spacings); absorbing: the graded
    layer's thickness, m (default 0: Lysmer dashpots alone, see the module
    docstring). damping: the bonds' damping
    ratio (material damping, the seed's eq. 5.28), default 0.
    """
    checks.scalars(length=length, diameter=diameter, spacing=spacing, stickup=stickup,
                   damping=damping)
    checks.positive("length", length, "m")
    checks.positive("diameter", diameter, "m")
    checks.positive("spacing", spacing, "m")
    checks.non_negative("stickup", stickup, "m")
    checks.non_negative("damping", damping)
    checks.choice("toe", toe, piles.TOES)
    if diameter < 3 * spacing:
        raise InputError(f"diameter={diameter!r} m is under 3 lattice spacings "
                         f"({3 * spacing} m): use spacing <= {diameter / 3:.4g} m")
    if stickup >= length:
        raise InputError(f"stickup={stickup!r} m must be less than the length {length} m")
    concrete = piles.as_material(Material(40e9, 0.2, 2400.0) if concrete is None
                                 else concrete, "concrete")
    if soil is None:
        soil = [SoilLayer(stickup, length + 100.0, 200.0, 1900.0, 0.3)]
    layers = piles.soil_layers(soil, length)
    if layers and abs(layers[0].top - stickup) > 1e-9:
        raise InputError(f"the first soil layer's top={layers[0].top!r} m must be the "
                         f"ground surface, stickup={stickup!r} m below the head")
    records = piles.defect_records(defects, length)
    hammer = piles.hammer_record(hammer)
    ppw = concrete.bar_speed * hammer.pulse_width / spacing
    if ppw < MIN_POINTS_PER_WAVELENGTH:
        raise InputError(
            f"spacing={spacing!r} m resolves the {hammer.pulse_width * 1e3:.3g} ms pulse "
            f"with {ppw:.1f} points per wavelength (bar speed x pulse width / spacing); "
            f"at least {MIN_POINTS_PER_WAVELENGTH:.0f} are needed: use spacing <= "
            f"{concrete.bar_speed * hammer.pulse_width / MIN_POINTS_PER_WAVELENGTH:.3g} m "
            "or a longer pulse")
    for k, layer in enumerate(layers):
        soil_ppw = layer.shear_wave_speed * hammer.pulse_width / spacing
        if soil_ppw < SOIL_POINTS_PER_WAVELENGTH:
            warnings.warn(
                f"soil[{k}] (Vs = {layer.shear_wave_speed} m/s) has {soil_ppw:.1f} "
                f"lattice points per shear wavelength (fewer than "
                f"{SOIL_POINTS_PER_WAVELENGTH:.0f}): its shortest waves are dispersed",
                AccuracyWarning, stacklevel=2)
    default_extent = max(diameter, 10 * spacing)
    extent = default_extent if extent is None else extent
    depth_below_toe = default_extent if depth_below_toe is None else depth_below_toe
    checks.positive("extent", extent, "m")
    checks.positive("depth_below_toe", depth_below_toe, "m")
    absorbing = 0.0 if absorbing is None else absorbing
    checks.non_negative("absorbing", absorbing, "m")
    if layers and absorbing > min(extent, depth_below_toe):
        raise InputError(f"absorbing={absorbing!r} m must fit in the soil: at most "
                         f"min(extent, depth_below_toe) = {min(extent, depth_below_toe)} m")
    bulges = [d.area_ratio for d in records if d.kind == "bulge"]
    envelope = 0.5 * diameter * math.sqrt(max(bulges, default=1.0)) + 2 * spacing
    model, lat = _geometry(length, diameter, spacing, stickup, extent, depth_below_toe,
                           absorbing, bool(layers), toe,
                           0.5 * diameter if not bulges else envelope)
    sensor_nodes = _sensor_nodes(model, lat, sensors, diameter)
    hammer_nodes = _hammer_nodes(lat, model, hammer, diameter)
    model = dataclasses.replace(
        model, kinds=tuple(d.kind for d in records), fills=tuple(d.material for d in records),
        sided=tuple(d.angle is not None for d in records), sensor_nodes=sensor_nodes,
        hammer_nodes=int(hammer_nodes.size), toe=toe if layers else "free",
        section=section_factor(0.5 * diameter, spacing, concrete.poisson))
    load = Load("half_sine", hammer_nodes, np.array([0.0, 0.0, -1.0]))
    n = lat.n_nodes
    config = MechConfig(
        builder="shaft_wave",
        builder_args=_args(length=length, diameter=diameter, spacing=spacing,
                           concrete=concrete, soil=layers, defects=records, toe=toe,
                           hammer=hammer, sensors=tuple(map(tuple, np.reshape(
                               np.asarray(sensors, float), (-1, 2)).tolist())),
                           extent=extent, depth_below_toe=depth_below_toe,
                           stickup=stickup, absorbing=absorbing, damping=damping),
        reference=lat.position, radius=np.full(n, 0.5 * spacing), fixed=np.zeros(n, bool),
        bond_i=lat.bond_i, bond_j=lat.bond_j, bond_vector=lat.bond_vector,
        dashpots=damping > 0, viscous=bool(layers), loads=(load,),
        lattice_spacing=float(spacing), orientation="100", model=model)
    params = {
        "concrete": concrete.as_params(),
        "soil": [s.as_params() for s in layers],
        "defects": [d.as_params() for d in records],
        "hammer": hammer.as_params(),
        "damping": np.float64(damping),
    }
    return Scene(config, params, initial_state(n, lat.n_bonds))


def _args(**kwargs):
    return tuple(sorted((k, repr(v)) for k, v in kwargs.items()))


def _geometry(length, diameter, spacing, stickup, extent, below, absorbing, has_soil, toe,
              envelope):
    """(ShaftModel without defects/sensors, Lattice)."""
    d = spacing
    unit = d / math.sqrt(2.0)  # half a cubic cell: the layer spacing
    R = 0.5 * diameter
    n_layers = max(2, int(round(length / unit)) + 1)
    lattice_length = (n_layers - 1) * unit
    half = R + (extent if has_soil else 0.0)
    depth_total = lattice_length + (below if has_soil else 0.0)
    a = 2.0 * unit
    nxy = int(math.ceil(2.0 * half / a)) + 1
    nz = int(math.ceil(depth_total / a)) + 1
    lat = lattice.fcc_box((nxy, nxy, nz), spacing, "100")
    # A node on the axis in the head layer: q_x + q_y + q_z even, q_z = 2 nz - 1.
    qx, qy = nxy, nxy - 1
    offset = -np.array([qx, qy, 2 * nz - 1], float) * unit
    lat = lat.translated(offset)
    pos = lat.position
    depth = -pos[:, 2]  # below the head
    r = np.hypot(pos[:, 0], pos[:, 1])
    tol = 1e-9 * d
    shaft = (r <= R + tol) & (depth <= lattice_length + tol)
    # Without soil a bulge needs nodes outside the nominal section (void until
    # the bulge fills them).
    keep = (r <= envelope + tol) & (depth <= lattice_length + tol)
    if has_soil:
        in_box = ((np.abs(pos[:, 0]) <= half + tol) & (np.abs(pos[:, 1]) <= half + tol)
                  & (depth <= depth_total + tol))
        keep |= in_box & (depth >= stickup - tol)
    lat = lat.subset(keep)
    pos = lat.position
    depth = -pos[:, 2]
    r = np.hypot(pos[:, 0], pos[:, 1])
    shaft = ((r <= R + tol) & (depth <= lattice_length + tol)).astype(float)
    # Depth into the absorbing layer (0 inside, 1 at the outer faces).
    lo = pos.min(0)
    hi = pos.max(0)
    if has_soil:
        reach = np.stack([pos[:, 0] - (hi[0] - absorbing), (lo[0] + absorbing) - pos[:, 0],
                          pos[:, 1] - (hi[1] - absorbing), (lo[1] + absorbing) - pos[:, 1],
                          (lo[2] + absorbing) - pos[:, 2]], axis=1)
        s = np.clip(reach.max(1) / absorbing, 0.0, 1.0) if absorbing > 0 else 0.0 * depth
        faces = np.stack([
            (np.abs(pos[:, 0] - hi[0]) < tol) | (np.abs(pos[:, 0] - lo[0]) < tol),
            (np.abs(pos[:, 1] - hi[1]) < tol) | (np.abs(pos[:, 1] - lo[1]) < tol),
            np.abs(pos[:, 2] - lo[2]) < tol], axis=1).astype(float)
    else:
        s = np.zeros(len(pos))
        faces = np.zeros((len(pos), 3))
    below_toe = ((r <= R + tol) & (depth > lattice_length)).astype(float)
    mid = 0.5 * (depth[lat.bond_i] + depth[lat.bond_j])
    axial = np.abs(lat.bond_vector[:, 2]) > tol
    model = ShaftModel(
        length=float(length), diameter=float(diameter), spacing=float(d), radius=R,
        stickup=float(stickup), node_volume=lat.node_volume, depth=depth,
        x=pos[:, 0].copy(), y=pos[:, 1].copy(), shaft=shaft, below_toe=below_toe,
        absorbing=s, faces=faces, bond_i=lat.bond_i.astype(np.int32),
        bond_j=lat.bond_j.astype(np.int32),
        bond_axial=axial.astype(float), mass_fraction=mass_fraction(lat),
        bond_depth=mid, bond_shaft=shaft[lat.bond_i] * shaft[lat.bond_j],
        absorbing_thickness=float(absorbing), has_soil=has_soil,
        lattice_length=float(lattice_length), toe=toe)
    return model, lat


def _head_nodes(model: ShaftModel):
    return np.nonzero((model.depth < 0.5 * model.layer_width) & (model.shaft > 0.5))[0]


def _sensor_nodes(model, lat, sensors, diameter) -> tuple:
    pts = np.asarray(sensors, float)
    if pts.ndim == 1 and pts.size == 2:
        pts = pts[None]
    if pts.ndim != 2 or pts.shape[1] != 2 or not len(pts):
        raise InputError(f"sensors={sensors!r} must be a list of (r, angle) pairs "
                         "(m from the axis, degrees from +x)")
    head = _head_nodes(model)
    out = []
    for k, (r, angle) in enumerate(pts):
        if not (0.0 <= r <= 0.5 * diameter):
            raise InputError(f"sensors[{k}] at r={float(r)!r} m is off the head: r must "
                             f"lie in [0, {0.5 * diameter}] m (the shaft's radius)")
        p = np.array([r * math.cos(math.radians(angle)), r * math.sin(math.radians(angle))])
        dist = np.hypot(model.x[head] - p[0], model.y[head] - p[1])
        out.append(int(head[np.argmin(dist)]))
    return tuple(out)


def _hammer_nodes(lat, model, hammer, diameter) -> np.ndarray:
    head = _head_nodes(model)
    px, py = hammer.position
    if math.hypot(px, py) > 0.5 * diameter:
        raise InputError(f"hammer.position={hammer.position!r} is off the head: its "
                         f"distance from the axis must be <= {0.5 * diameter} m")
    dist = np.hypot(model.x[head] - px, model.y[head] - py)
    nodes = head[dist <= hammer.radius + 1e-9]
    return nodes if nodes.size else head[[np.argmin(dist)]]
