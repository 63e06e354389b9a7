"""The linear spring-dashpot law (``dshaft.contacts.linear``): one pair against its
closed form (normal spring and dashpot, tangential spring and Coulomb cap), and whole
collisions against the exact restitution and contact time of seed eq. 5.28."""

import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.contacts import linear
from dshaft.contacts.kinematics import PairGeometry
from dshaft.validation import contacts as contact_cases
from dshaft.validation.reference import linear_contact_time

RADIUS = 0.01
MASS = 2500.0 * 4.0 / 3.0 * np.pi * RADIUS**3
KN, KS, ZETA, DT = 1e5, 4e4, 0.3, 1e-6


@pytest.mark.parametrize("friction,slips", [(None, False), (0.5, False), (0.005, True)])
def test_linear_pair_matches_closed_form(precision, friction, slips):
    """Overlap 1e-4 m, approach 0.2 m/s, tangential 3 m/s over one step from a fresh
    spring: N = kn delta + C v, T = ks v_t dt unless it exceeds f N (then f N, and
    the slip dissipates f N times the slip length)."""
    n = np.array([0.0, 0.6, 0.8])
    t_dir = np.array([1.0, 0.0, 0.0])
    delta, approach, v_t = 1e-4, 0.2, 3.0
    m_star = 0.5 * MASS
    geom = PairGeometry(*(jnp.asarray(x, precision) for x in (
        n, delta, -approach * n + v_t * t_dir, RADIUS, RADIUS, m_star)))
    params = {k: jnp.asarray(v, precision)
              for k, v in dict(kn=KN, ks=KS, damping=ZETA).items()}
    history = linear.init_history((), precision)
    force, tangential, history, dissipated, energy = linear.pair(
        params, geom, history, jnp.asarray(DT, precision), friction, True)

    c = 2 * ZETA * np.sqrt(m_star * KN)
    normal = KN * delta + c * approach
    trial = KS * v_t * DT
    t_mag = min(trial, friction * normal) if friction is not None else trial
    assert (trial > t_mag) == slips
    slip_work = friction * normal * (trial - t_mag) / KS if slips else 0.0
    rtol = 1e-12 if precision == "float64" else 2e-6
    np.testing.assert_allclose(np.asarray(tangential), t_mag * t_dir, rtol=rtol,
                               atol=rtol * t_mag)
    np.testing.assert_allclose(np.asarray(force), -normal * n + t_mag * t_dir,
                               rtol=rtol, atol=rtol * normal)
    np.testing.assert_allclose(np.asarray(history["shear"]), t_mag / KS * t_dir,
                               rtol=rtol, atol=rtol * t_mag / KS)
    assert float(dissipated) == pytest.approx(c * approach**2 * DT + slip_work,
                                              rel=rtol)
    assert float(energy) == pytest.approx(
        0.5 * KN * delta**2 + 0.5 * t_mag**2 / KS, rel=rtol)


@pytest.mark.parametrize("restitution", [0.3, 0.8])
def test_linear_restitution_and_contact_time(precision, restitution):
    measured = contact_cases.measure_linear_restitution(
        True, restitution=restitution, dtype=precision)
    assert abs(measured / restitution - 1) < 4e-3
    scene = dshaft.scenes.binary_collision(
        contact="linear", kn=KN, restitution=restitution
    )
    zeta = float(scene.params["damping"])
    t_c = linear_contact_time(KN, MASS, zeta)
    times, overlap, _ = contact_cases.collision_record(scene, t_c / 1000, 1.2 * t_c,
                                                      precision)
    # The force is not clipped, so the overlap returns to zero at t_c (5.28); the
    # dashpot sees the half-step velocity, a first-order phase lag (1.3e-3 at
    # t_c/400 for e = 0.3).
    assert contact_cases.contact_end(times, overlap)[0] == pytest.approx(t_c, rel=7e-4)
