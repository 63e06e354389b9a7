"""The critical time step: Lanczos against exact and dense eigenvalues, the contact
laws' stiffness, and the refusal of an unstable step."""

import numpy as np
import pytest

import dshaft
from dshaft.errors import StabilityError
from dshaft.mechanics import timestep


def test_chain_critical_step_matches_sqrt_m_over_k():
    # A fixed-free chain's highest frequency tends to 2 sqrt(k/m): h_crit -> sqrt(m/k).
    scene = dshaft.scenes.ball_chain(n_balls=200, kn=4000.0, mass=1.5708, restitution=1.0)
    h = timestep.critical_time_step(scene.config, scene.params)
    exact_omega = 2 * np.sqrt(4000.0 / 1.5708) * np.cos(np.pi / (2 * 199 + 1))
    assert h == pytest.approx(2 / exact_omega / 1.02, rel=2e-3)
    assert h == pytest.approx(np.sqrt(1.5708 / 4000.0), rel=0.03)


def test_critical_step_of_fcc_block_against_dense_eigenvalues():
    scene = dshaft.scenes.fcc_block(cells=(2, 2, 2), spacing=0.1, kn=1e6, ks=3e5,
                                    fixed="none", rotations=False)
    cfg = scene.config
    n = cfg.n_particles
    k = np.zeros((3 * n, 3 * n))
    for i, j, v in zip(cfg.bond_i, cfg.bond_j, cfg.bond_vector):
        e = v / np.linalg.norm(v)
        block = 1e6 * np.outer(e, e) + 3e5 * (np.eye(3) - np.outer(e, e))
        for a, b, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            k[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * block
    omega = np.sqrt(np.linalg.eigvalsh(k / float(scene.params["mass"])).max())
    assert timestep.omega_max(cfg, scene.params) == pytest.approx(1.02 * omega, rel=1e-3)


def test_each_contact_law_gives_its_own_stiffness():
    # Linear: the spring itself, two masses m on one spring k: omega = sqrt(2k/m).
    lin = dshaft.scenes.binary_collision(contact="linear", kn=1e5, radius=0.01)
    m = float(lin.params["mass"])
    omega = timestep.omega_max(lin.config, lin.params, lin.state.velocity)
    assert omega == pytest.approx(1.02 * np.sqrt(2e5 / m), rel=1e-6)
    # Hertz: the tangent stiffness at the overlap the impact energy produces,
    # 2 E* a with a = sqrt(R* delta), delta from 15 m* v^2 / (16 E* sqrt R*), v the
    # bound 2 max|v_i| on the approach speed (here exactly the approach speed 1 m/s).
    hz = dshaft.scenes.binary_collision(contact="hertz", radius=0.01, velocity=1.0)
    e_star = 7e10 / (2 * (1 - 0.22**2))
    r_star, m_star = 0.005, 0.5 * float(hz.params["mass"])
    delta = (15 * m_star * 1.0**2 / (16 * e_star * np.sqrt(r_star))) ** 0.4
    k_t = 2 * e_star * np.sqrt(r_star * delta)
    omega = timestep.omega_max(hz.config, hz.params, hz.state.velocity)
    assert omega == pytest.approx(1.02 * np.sqrt(2 * k_t / float(hz.params["mass"])),
                                  rel=1e-6)


def test_cached_step_follows_the_parameter_values():
    scene = dshaft.scenes.ball_chain(n_balls=20)
    h1 = timestep.critical_time_step(scene.config, scene.params)
    h4 = timestep.critical_time_step(scene.config, dict(scene.params, kn=np.float64(16e3)))
    assert h4 == pytest.approx(h1 / 2, rel=1e-6)
    assert timestep.critical_time_step(scene.config, scene.params) == h1


def test_unstable_dt_is_refused_with_the_limit():
    scene = dshaft.scenes.ball_chain()
    h = timestep.critical_time_step(scene.config, scene.params)
    with pytest.raises(StabilityError, match=f"{h:.6g}"):
        dshaft.run(scene, n_steps=10, dt=1.01 * h)
