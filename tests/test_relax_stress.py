"""Dynamic relaxation (seed Fig. 5.8) and Love-Weber stress (5.17)."""

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.stress import average_stress

M, G, KN = 1.5708, 9.81, 4000.0
TOP = 8.0 - 36.0 * M * G / KN  # every contact carries the weight above it


@pytest.mark.parametrize("method,scene_e", [("adaptive", 1.0), ("viscous", 0.2), ("local", 1.0)])
def test_stack_relaxes_to_the_static_solution(method, scene_e):
    scene = dshaft.scenes.ball_stack(restitution=scene_e)
    relaxed = dshaft.relax(scene, method=method, tol=1e-7, max_iterations=200_000)
    assert relaxed.converged and relaxed.residual <= 1e-7
    assert relaxed.position[8, 2] == pytest.approx(TOP, abs=1e-6)
    assert relaxed.history.shape == (relaxed.iterations,)
    assert relaxed.history[-1] == pytest.approx(relaxed.residual)


def test_adaptive_beats_viscous_on_the_stack():
    viscous = dshaft.relax(dshaft.scenes.ball_stack(restitution=0.2), method="viscous")
    adaptive = dshaft.relax(dshaft.scenes.ball_stack(), method="adaptive")
    assert viscous.iterations / adaptive.iterations >= 3


def test_adaptive_beats_viscous_on_a_block_fast_variant():
    common = dict(cells=(5, 5, 5), spacing=0.05, kn=1e7, gravity=9.81, fixed="bottom")
    a = dshaft.relax(dshaft.scenes.fcc_block(**common), method="adaptive", tol=1e-4)
    v = dshaft.relax(dshaft.scenes.fcc_block(restitution=0.2, **common), method="viscous",
                     tol=1e-4)
    assert a.converged and v.converged
    assert v.iterations / a.iterations >= 4
    # Equilibrium: every free node's resultant is tiny next to its weight.
    free = ~np.asarray(dshaft.scenes.fcc_block(**common).config.fixed)
    weight = float(dshaft.scenes.fcc_block(**common).params["mass"]) * 9.81
    assert np.max(np.abs(np.asarray(a.state.force)[free])) < 1e-3 * weight


def test_relaxed_block_stress_balances_its_weight():
    # For a static assembly sum_c l^c f^c = sum_i x_i F_int,i; with the base fixed at
    # z = 0 and gravity on the free nodes, -V sigma_zz = m g sum_free z_i exactly.
    scene = dshaft.scenes.fcc_block(cells=(3, 3, 5), spacing=0.1, density=2400.0, kn=1e7,
                                    gravity=9.81, fixed="bottom", periodic=(True, True, False))
    relaxed = dshaft.relax(scene, method="adaptive", tol=1e-10)
    assert relaxed.converged
    free = ~scene.config.fixed
    assert np.all(scene.config.reference[~free, 2] == 0.0)
    sigma = np.asarray(average_stress(scene, relaxed.state, volume=1.0))
    mass = float(scene.params["mass"])
    expected = mass * 9.81 * np.sum(np.asarray(relaxed.position)[free, 2])
    assert -sigma[2, 2] == pytest.approx(expected, rel=1e-8)


def test_love_weber_reproduces_lattice_elastic_constants():
    d, kn, eps = 0.1, 1e6, 1e-8
    scene = dshaft.scenes.fcc_block(cells=(3, 3, 3), spacing=d, kn=kn, fixed="none")
    ref = scene.config.reference
    volume = scene.config.n_bonds / 6 * d**3 / np.sqrt(2)
    a = np.sqrt(2) * d
    uniaxial = scene.state._replace(displacement=ref @ np.diag([0, 0, eps]))
    s = np.asarray(average_stress(scene, uniaxial, volume=volume))
    assert s[2, 2] / eps == pytest.approx(2 * kn / a, rel=1e-6)  # C11
    assert s[0, 0] / eps == pytest.approx(kn / a, rel=1e-6)  # C12
    shear = np.zeros((3, 3))
    shear[0, 2] = shear[2, 0] = eps / 2  # engineering shear strain eps
    s = np.asarray(average_stress(scene, scene.state._replace(displacement=ref @ shear),
                                  volume=volume))
    assert s[0, 2] / eps == pytest.approx(kn / a, rel=1e-6)  # C44
    # Compression is negative.
    s = np.asarray(average_stress(scene, scene.state._replace(displacement=-ref * eps),
                                  volume=volume))
    assert s[0, 0] < 0 and s[2, 2] < 0


def test_bad_relax_input():
    scene = dshaft.scenes.ball_stack()
    with pytest.raises(InputError, match="method"):
        dshaft.relax(scene, method="fast")
    with pytest.raises(InputError, match="tol"):
        dshaft.relax(scene, tol=0.0)
    with pytest.raises(InputError, match="viscous"):
        dshaft.relax(scene, method="adaptive", restitution=0.2)
