"""Validation of whole-structure statics: the shaft's static load test and the
thermal stress of a cylinder (issue 13, curing stress and cracking).

* ``load_test_elastic``: ``dshaft.scenes.load_test`` of a ``shaft_wave`` shaft
  without soil standing on its toe layer, held (end bearing on a rigid base), in
  its linear range: the head stiffness against the bar's ``E A / L``, with the
  lattice's own section ``A`` (``d^2`` per node of a layer, each counted by its
  ``mass_fraction``: the staircase's area, which the scene's ``section_factor``
  gives the concrete's ``E``) and lattice length ``L`` (head node to toe node).
  What remains is the ends': the held toe layer cannot expand laterally (a rough
  base), which stiffens the shaft by about ``0.02 D / L`` (0.81, 0.37, 0.21 % at
  ``L/D`` = 2.5, 5, 10 with ``R/d`` = 3), so the tolerance is 1 % at ``L/D`` = 5.
  ``load_test_elastic_bar``: the same shaft at twice the lattice length (the
  same toe layer: the "100" lattice's layers alternate between two kinds, whose
  ends differ by up to 1e-3); the compliance's growth ``(1/K_2 - 1/K_1) / (L_2 -
  L_1)`` is ``1/(E A)`` with the ends' share cancelled: against the same ``E A``
  at 3e-4 (measured 3.6e-5 and 1.3e-4 at R/d = 3 and 6; the section factor is
  solved to 1e-10, and the bond law's geometric nonlinearity is O(strain), here
  2.5e-5).
  ``load_test_elastic_linearity``: the spread of the secant stiffness over the
  load steps, each relaxed from the last (0 for a linear shaft; the central-force
  bonds' exact kinematics make it O(strain)).
  ``load_test_elastic_winkler``: a ``pile_1d`` in one soil layer on a rock toe:
  its shaft springs ``2.75 G`` per metre and Lysmer's toe spring, the 1-D
  closed form ``E A lambda (K_b + E A lambda t) / (E A lambda + K_b t)``
  (``reference.winkler_head_stiffness``), exact for the rod up to its lumping,
  O((lambda dz)^2) (1.4e-5 at 100 segments, 3.5e-6 at 200): tolerance 1e-4.
* ``thermal_stress_cylinder_*``: a long bonded cylinder (a "100" FCC lattice,
  periodic along its axis: plane strain) with the parabolic temperature
  ``T = T0 + dT (1 - r^2 / R^2)`` (``temperature_change`` per node), relaxed; the
  Love-Weber stress of each node (its 12 bonds' ``l (x) f / 2`` over its volume),
  projected on its polar axes, fitted by ``a + b r^2`` (the exact solution's form)
  over the nodes at least 1.5 spacings inside the surface (the staircase surface's
  own nodes are left out of the fit), against the closed form
  (``reference.cylinder_thermal_stress``): hoop stress at the surface
  ``M dT / 2`` (tension) and at the centre ``-M dT / 4``, radial at the centre
  ``-M dT / 4``. The lattice: the bonds in the section plane are half as stiff
  as those with an axial component (``kn_plane = kn / 2``), which makes the
  central-force lattice transversely isotropic (``C66 = (C11 - C12)/2``: C11 =
  3 u kn / 2, C12 = C66 = u kn / 2, C13 = u kn, u = 1/(sqrt 2 d)), so the
  isotropic solution holds with ``lambda -> C12``, ``mu -> C66`` and the thermal
  modulus ``(3 lambda + 2 mu) alpha -> (C11 + C12 + C13) alpha``:
  ``M = 2 C66 (C11 + C12 + C13) alpha / C11 = sqrt 2 kn alpha / d``, exact for
  this lattice; the ``alpha E / (1 - nu)`` of an isotropic solid is its special
  case (the lattice's own in-plane constants are those of an isotropic solid of
  ``E = 1.25 u kn`` and ``nu = 0.25``, but its C13 is twice that solid's, so the
  isotropic formula would be 17 % low). ``R`` is the section the bonds fill,
  ``pi R^2 = d^2 x`` (bonds per layer) / 6 (each node's volume ``d^3 / sqrt 2``
  holds 6 bonds; the volume the Love-Weber averages of ``thermal_stress_*`` use):
  where a staircase's traction-free surface lies is uncertain by a fraction of a
  spacing (the fit's constant puts it 0.05-0.08 d outside this ``R`` at R/d = 8-16)
  and a surface moved by ``delta`` shifts the stresses by ``M dT delta / (2 R)``,
  ``2 delta / R`` of ``M dT / 4``. Measured error of the centre stress: 1.1, 1.4,
  0.95, 0.70, 0.43 % at R/d = 8, 12, 16, 24, 32 (the surface's 0.7 ... 0.13 %), so
  the tolerance is 3 % in the fast variant (R/d = 8) and 2 % in the full one
  (R/d = 16).
"""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import dshaft
from dshaft import lattice
from dshaft.contacts.bonds import bond_forces
from dshaft.mechanics import loads as ld
from dshaft.mechanics.config import MechConfig, initial_state
from dshaft.mechanics.terms import scene_params
from dshaft.scene import Scene
from dshaft.scenes import piles
from dshaft.scenes.pile_1d import SHAFT_SPRING, lysmer_toe
from dshaft.validation import reference
from dshaft.validation.case import Case, Producer, is_double, make_case

CONCRETE = dshaft.Material(40e9, 0.2, 2400.0)
# The head stress of the linear-range load test, Pa (strain 2.5e-5).
HEAD_STRESS = 1e6
LOAD_STEPS = 3
# float32's floor of the out-of-balance ratio is about 5e-5 on the shaft, 2e-4 on
# the rod (one loaded node among stiff springs) and 3e-6 on the cylinder.


def _free_shaft(length, diameter, spacing):
    return dshaft.scenes.shaft_wave(length=length, diameter=diameter, spacing=spacing,
                                    concrete=CONCRETE, soil=[],
                                    hammer=dshaft.Hammer(pulse_width=5e-3))


def _lattice_area(model) -> float:
    """The staircase section's area, m^2: ``d^2`` per node of a layer counted by
    its ``mass_fraction``, the mean over the shaft's layers."""
    layer = np.rint(model.depth / model.layer_width).astype(np.int64)
    weight = model.mass_fraction * model.shaft
    per_layer = np.bincount(layer, weight)[: int(layer.max()) + 1]
    return float(model.spacing**2 * np.mean(per_layer[1:-1]))


def _shaft_stiffness(length, diameter, spacing, dtype, steps=LOAD_STEPS):
    """(load test, model, E A) of a free shaft on its toe, to a head stress
    HEAD_STRESS in ``steps``."""
    shaft = _free_shaft(length, diameter, spacing)
    model = shaft.config.model
    ea = CONCRETE.youngs * _lattice_area(model)
    load = HEAD_STRESS * 0.25 * math.pi * diameter**2
    tol = 1e-11 if is_double(dtype) else 2e-4
    test = dshaft.scenes.load_test(shaft, max_load=load, steps=steps, tol=tol,
                                   dtype=dtype)
    return test, model, ea


def _winkler_case(fast: bool, dtype) -> Case:
    length, diameter, layer = 10.0, 0.6, dshaft.SoilLayer(0.0, 10.0, 150.0, 1900.0, 0.3)
    segments = 100 if fast else 200
    pile = dshaft.scenes.pile_1d(length=length, diameter=diameter, n_segments=segments,
                                 concrete=CONCRETE, soil=[layer], toe="rock",
                                 hammer=dshaft.Hammer(pulse_width=2e-3))
    tol = 1e-11 if is_double(dtype) else 1e-3
    test = dshaft.scenes.load_test(pile, max_load=1e5, steps=1, tol=tol, dtype=dtype)
    ea = CONCRETE.youngs * 0.25 * math.pi * diameter**2
    g = layer.density * layer.shear_wave_speed**2
    toe, _ = lysmer_toe(piles.ROCK, 0.5 * diameter)
    exact = reference.winkler_head_stiffness(ea, length, SHAFT_SPRING * g, toe)
    return make_case(
        "load_test_elastic_winkler", test.stiffness, exact, "N/m",
        # float32 stops the relaxation at 1e-3 (its floor is 2e-4): 0.6 % off
        1e-4 if is_double(dtype) else 1e-2,
        passed=None if test.summary["converged"] else False,
        note=f"pile_1d {length:g} m x {diameter:g} m, {segments} segments, Vs "
             f"{layer.shear_wave_speed:g} m/s (k_s = 2.75 G), rock toe (K_b = "
             f"{toe:.3g} N/m); lambda L = "
             f"{math.sqrt(SHAFT_SPRING * g / ea) * length:.3f}; "
             f"{test.summary['iterations']} DR it")


def load_test_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """The static load test of an end-bearing shaft and of a rod in soil."""
    diameter, spacing = (0.3, 0.05) if fast else (0.6, 0.05)
    length = 5.0 * diameter
    test, model, ea = _shaft_stiffness(length, diameter, spacing, dtype)
    # Twice the lattice length: the same number of layers' parity, so the same
    # toe layer (its two kinds stiffen the end differently, by up to 1e-3).
    long_test, long_model, _ = _shaft_stiffness(2 * model.lattice_length, diameter,
                                                spacing, dtype, steps=1)
    exact = reference.bar_head_stiffness(ea, model.lattice_length)
    nominal = reference.bar_head_stiffness(
        CONCRETE.youngs * 0.25 * math.pi * diameter**2, model.lattice_length)
    growth = (1.0 / long_test.stiffness - 1.0 / test.stiffness) / (
        long_model.lattice_length - model.lattice_length)
    secant = test.loads / test.settlements
    spread = float(np.ptp(secant) / test.stiffness)
    converged = test.summary["converged"] and long_test.summary["converged"]
    double = is_double(dtype)
    where = (f"D = {diameter:g} m, d = {spacing:g} m "
             f"(R/d = {0.5 * diameter / spacing:g}), {test.summary['kernel']}")
    return [
        make_case("load_test_elastic", test.stiffness, exact, "N/m", 1e-2,
                  passed=None if converged else False,
                  note=f"shaft alone on its held toe layer, L = "
                       f"{model.lattice_length:.4f} m (L/D = {length / diameter:g}), "
                       f"{where}; E A/L with the staircase's area "
                       f"{ea / CONCRETE.youngs:.5g} m^2 (nominal pi D^2/4 gives "
                       f"{nominal:.4g} N/m, {nominal / exact - 1:+.1%}); "
                       f"{test.summary['iterations']} DR it"),
        make_case("load_test_elastic_bar", 1.0 / growth, ea, "N",
                  3e-4 if double else 1e-2, passed=None if converged else False,
                  note=f"E A from the compliance's growth between L = "
                       f"{model.lattice_length:.4f} and "
                       f"{long_model.lattice_length:.4f} m (the ends' share cancels)"),
        make_case("load_test_elastic_linearity", spread, 0.0, "1",
                  1e-3 if double else 1e-2, rel_error=spread,
                  note=f"{LOAD_STEPS} steps to a head stress of {HEAD_STRESS:g} Pa, "
                       "each relaxed from the last: spread of the secant stiffness "
                       "over the fitted one"),
        _winkler_case(fast, dtype),
    ]


# --- the cylinder ---------------------------------------------------------------------

CYLINDER = dict(spacing=0.05, kn=1e7, density=2400.0, expansion=1e-5, rise=20.0)


def cylinder_scene(radius: float, spacing: float, kn: float, density: float) -> Scene:
    """A bonded "100" FCC cylinder of ``radius`` (m) about the z axis, two cubic
    cells (four node layers) long and periodic along z: bonds in the xy
    plane ``kn / 2``, the others ``kn`` (N/m), nodes ``density x d^3 / sqrt 2``."""
    unit = spacing / math.sqrt(2.0)
    n = math.ceil(radius / (2.0 * unit)) + 2
    lat = lattice.fcc_box((2 * n, 2 * n, 2), spacing, "100", (False, False, True))
    lat = lat.translated(-np.array([2 * n, 2 * n, 0.0]) * unit)
    lat = lat.subset(np.hypot(lat.position[:, 0], lat.position[:, 1])
                     <= radius + 1e-9 * spacing)
    plane = np.abs(lat.bond_vector[:, 2]) < 1e-9 * spacing
    config = MechConfig(
        builder="cylinder", builder_args=(("radius", repr(radius)),),
        reference=lat.position, radius=np.full(lat.n_nodes, 0.5 * spacing),
        fixed=np.zeros(lat.n_nodes, bool), bond_i=lat.bond_i, bond_j=lat.bond_j,
        bond_vector=lat.bond_vector, dashpots=False, lattice_spacing=float(spacing),
        orientation="100")
    params = scene_params(mass=density * lat.node_volume,
                          kn=np.where(plane, 0.5 * kn, kn))
    return Scene(config, params, initial_state(lat.n_nodes, lat.n_bonds))


def node_stress(scene: Scene, state) -> np.ndarray:
    """(N, 3, 3) Love-Weber stress of each node, Pa (tension positive): half of
    each of its bonds' ``-l (x) f`` over its volume ``d^3 / sqrt 2`` (seed eq.
    5.17 on one node's share); a node on a free surface stands for less volume."""
    config, params = scene.config, scene.params
    disp = jnp.asarray(state.displacement)
    out = bond_forces(config, params, disp, jnp.zeros_like(disp), None,
                      jnp.asarray(state.bond_intact), None, ld.masses(config, params),
                      0.0)
    branch = jnp.asarray(config.bond_vector) + disp[config.bond_j] - disp[config.bond_i]
    half = 0.5 * branch[:, :, None] * (-out.force_i)[:, None, :]
    total = jnp.zeros((config.n_particles, 3, 3), half.dtype)
    total = total.at[config.bond_i].add(half).at[config.bond_j].add(half)
    return -np.asarray(total) * math.sqrt(2.0) / config.lattice_spacing**3


def _polar(stress, x, y):
    """(hoop, radial) components of (N, 3, 3) stresses at (x, y)."""
    theta = np.arctan2(y, x)
    c, s = np.cos(theta), np.sin(theta)
    sxx, syy = stress[:, 0, 0], stress[:, 1, 1]
    sxy = 0.5 * (stress[:, 0, 1] + stress[:, 1, 0])
    radial = c * c * sxx + s * s * syy + 2 * c * s * sxy
    hoop = s * s * sxx + c * c * syy - 2 * c * s * sxy
    return hoop, radial


def thermal_cylinder_cases(fast: bool, plots: Path | None, dtype) -> list[Case]:
    """A long cylinder with a parabolic radial temperature, relaxed in plane strain."""
    p = CYLINDER
    d = p["spacing"]
    radius = (8 if fast else 16) * d
    scene = cylinder_scene(radius, d, p["kn"], p["density"])
    ref = scene.config.reference
    layers = len(np.unique(np.round(ref[:, 2] / d, 6)))
    # Each node's volume d^3/sqrt 2 holds 6 bonds: the section the bonds fill.
    r_eq = d * math.sqrt(scene.config.n_bonds / (6 * layers) / math.pi)
    r = np.hypot(ref[:, 0], ref[:, 1])
    rise = p["rise"] * (1.0 - (r / r_eq) ** 2)
    scene = scene.with_params(expansion=p["expansion"], temperature_change=rise)
    double = is_double(dtype)
    relaxed = dshaft.relax(scene, tol=1e-11 if double else 2e-5, dtype=dtype)
    stress = node_stress(scene, relaxed.state)
    hoop, radial = _polar(stress, ref[:, 0], ref[:, 1])
    inner = r <= r_eq - 1.5 * d
    basis = np.stack([np.ones(inner.sum()), (r[inner] / r_eq) ** 2], axis=1)
    (h0, h1), *_ = np.linalg.lstsq(basis, hoop[inner], rcond=None)
    (q0, q1), *_ = np.linalg.lstsq(basis, radial[inner], rcond=None)
    modulus = math.sqrt(2.0) * p["kn"] * p["expansion"] / d
    exact_hoop, _ = reference.cylinder_thermal_stress(r, r_eq, modulus, p["rise"])
    scale = modulus * p["rise"] / 4.0
    rms = float(np.sqrt(np.mean((hoop[inner] - exact_hoop[inner]) ** 2)) / scale)
    (surface, centre), (_, centre_radial) = reference.cylinder_thermal_stress(
        np.array([r_eq, 0.0]), r_eq, modulus, p["rise"])
    tol = 0.03 if fast else 0.02
    ok = None if relaxed.converged else False
    where = (f"R = {r_eq:.4f} m (R/d = {r_eq / d:.2f}, pi R^2 = d^2 bonds/6 a layer), "
             f"{scene.n_particles} nodes, dT = {p['rise']:g} K, alpha = "
             f"{p['expansion']:g}/K; fit a + b r^2 over {int(inner.sum())} nodes "
             f"r <= R - 1.5 d; adaptive DR {relaxed.iterations} it")
    return [
        make_case("thermal_stress_cylinder_surface", h0 + h1, surface, "Pa", tol,
                  passed=ok, note=f"hoop stress at r = R, M dT/2 with M = sqrt 2 kn "
                                  f"alpha/d; {where}"),
        make_case("thermal_stress_cylinder_centre", h0, centre, "Pa", tol,
                  passed=ok, note=f"hoop stress at r = 0, -M dT/4; rms of the "
                                  f"nodes' hoop stress from the exact one {rms:.1%} "
                                  "of M dT/4"),
        make_case("thermal_stress_cylinder_radial", q0, centre_radial, "Pa", tol,
                  passed=ok, note=f"radial stress at r = 0, -M dT/4 (fitted at the "
                                  f"surface: {q0 + q1:.3g} Pa, exact 0)"),
    ]


PRODUCERS = [
    Producer(("load_test_elastic", "load_test_elastic_bar",
              "load_test_elastic_linearity", "load_test_elastic_winkler"),
             load_test_cases),
    Producer(("thermal_stress_cylinder_surface", "thermal_stress_cylinder_centre",
              "thermal_stress_cylinder_radial"), thermal_cylinder_cases),
]

