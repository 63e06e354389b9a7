"""Love-Weber average stress (``dshaft.stress``, seed eq. 5.17): the lattice's elastic
constants under uniform strain, and a relaxed block's stress balancing its weight."""

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.mechanics.stress import average_stress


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


def test_relaxed_block_stress_balances_its_weight():
    # For a static assembly sum_c l^c f^c = sum_i x_i F_int,i; with the base fixed at
    # z = 0 and gravity on the free nodes, -V sigma_zz = m g sum_free z_i exactly.
    scene = dshaft.scenes.fcc_block(cells=(3, 3, 5), spacing=0.1, density=2400.0,
                                    kn=1e7, gravity=9.81, fixed="bottom",
                                    periodic=(True, True, False))
    relaxed = dshaft.relax(scene, method="adaptive", tol=1e-10)
    assert relaxed.converged
    free = ~scene.config.fixed
    assert np.all(scene.config.reference[~free, 2] == 0.0)
    sigma = np.asarray(average_stress(scene, relaxed.state, volume=1.0))
    mass = float(scene.params["mass"])
    expected = mass * 9.81 * np.sum(np.asarray(relaxed.position)[free, 2])
    assert -sigma[2, 2] == pytest.approx(expected, rel=1e-8)


def test_bad_stress_input():
    with pytest.raises(InputError, match="bonded"):
        average_stress(dshaft.scenes.ball_stack())
    scene = dshaft.scenes.fcc_block(cells=(2, 2, 2))
    with pytest.raises(InputError, match="region"):
        average_stress(scene, region=np.ones(3, bool))
