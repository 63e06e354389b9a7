"""Thermal strain as a bond-law term (issue 13's foundation): ``expansion`` (alpha_T,
1/K) and ``temperature_change`` (dT, K; a scalar or one value per particle, a bond
takes the mean of its ends) make a bond's rest length ``L0 (1 + alpha_T dT)``.

Checks: a restrained lattice heated by dT carries the analytic stress (fully
restrained: ``E alpha dT / (1 - 2 nu)`` exactly; a bar restrained along its axis
only: ``E alpha dT``, up to its free surfaces), a free body heated uniformly expands
by ``alpha dT`` with no stress and no broken bond (breakage sees the mechanical
strain), every backend gives the same forces, gradients agree with central
differences, and bad input is refused.

The lattice: central springs ``kn`` on the "100" FCC lattice, ``a = sqrt(2) d``,
``C11 = 2 kn/a``, ``C12 = kn/a`` (PHYSICS.md 2), so ``E = 4 kn/(3 a)`` along
[100], ``nu = 1/3`` and ``E/(1 - 2 nu) = C11 + 2 C12 = 4 kn/a``.
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import scenes
from dshaft._util import cast
from dshaft.errors import InputError
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import PerformanceWarning, make_simulator
from dshaft.mechanics.stress import average_stress
from dshaft.params import schema
from dshaft.rollout import rollout
from dshaft.scene import Scene
from dshaft.validation import reference
from tests.test_heterogeneous import cylinder
from tests.test_stencil import _assert_same, _forces, _random

D, KN, ALPHA, DT = 0.05, 1e7, 1e-5, 20.0
A = np.sqrt(2.0) * D


def heated(scene, expansion=ALPHA, temperature_change=DT):
    return scene.with_params(expansion=expansion, temperature_change=temperature_change)


def profile(scene, seed=0):
    """A per-particle temperature change: a gradient along z plus noise, K."""
    ref = scene.config.reference
    rng = np.random.default_rng(seed)
    return DT * (ref[:, 2] / np.ptp(ref[:, 2])) + rng.uniform(-5.0, 5.0, len(ref))


def test_parameters_are_declared_and_switch_the_term_on():
    table = schema("mechanics")
    assert (table["expansion"].unit, table["expansion"].default) == ("1/K", 0.0)
    assert table["expansion"].minimum == 0.0
    assert (table["temperature_change"].unit, table["temperature_change"].default) == (
        "K", 0.0)
    assert table["temperature_change"].per_particle
    scene = scenes.fcc_block(cells=(2, 2, 2))
    assert not scene.config.thermal_strain
    assert float(scene.params["expansion"]) == 0.0
    assert heated(scene).config.thermal_strain
    assert scene.with_params(temperature_change=5.0).config.thermal_strain
    # Every bonded scene has the term: a chain heated, its ball 0 fixed, expands
    # freely by alpha dT along its length.
    chain = heated(scenes.ball_chain(n_balls=6, restitution=1.0), 1e-4, 50.0)
    relaxed = dshaft.relax(chain, tol=1e-12)
    top = relaxed.position[-1, 2]
    assert top == pytest.approx(5.0 * (1 + 1e-4 * 50.0), rel=1e-12)


def _held(scene):
    """The scene's initial state with its forces evaluated (stencil kernel); it is
    in equilibrium when the free nodes carry no force (then nothing moves)."""
    sim = make_simulator(scene.config, scene.params)
    assert sim.backend.describe() == "stencil/packed"
    _, state = prepare(scene, jnp.float64, sim)
    free = ~scene.config.fixed
    assert float(jnp.abs(state.force[free]).max()) < 1e-9 * KN * ALPHA * DT * D
    return state


def test_fully_restrained_block_carries_E_alpha_dT_over_1_minus_2nu():
    # Periodic on every axis, the box cannot grow: every bond is held at L0 and
    # pushes with kn alpha dT L0. Nothing moves, and sigma = -(C11 + 2 C12) alpha dT.
    scene = heated(scenes.fcc_block(cells=(3, 3, 3), spacing=D, kn=KN, fixed="none",
                                    periodic=(True, True, True)))
    sigma = np.asarray(average_stress(scene, _held(scene)))
    exact = -reference.fcc_restrained_thermal_stress(KN, D, ALPHA, DT, "full")
    assert exact == pytest.approx(-4 * KN / A * ALPHA * DT, rel=1e-14)
    np.testing.assert_allclose(np.diag(sigma), exact, rtol=1e-12)
    assert np.abs(sigma - np.diag(np.diag(sigma))).max() < 1e-12 * abs(exact)


def test_ends_fixed_along_the_axis_of_a_laterally_periodic_bar():
    # Fixed end layers and lateral periodicity: the same stress along the axis,
    # Love-Weber over the volume between the end planes (A H).
    base = scenes.fcc_block(cells=(2, 2, 4), spacing=D, kn=KN, fixed="none",
                            periodic=(True, True, False))
    z = base.config.reference[:, 2]
    ends = np.flatnonzero((z < z.min() + 0.25 * D) | (z > z.max() - 0.25 * D))
    scene = heated(scenes.fcc_block(cells=(2, 2, 4), spacing=D, kn=KN, fixed=ends,
                                    periodic=(True, True, False)))
    volume = (2 * A) ** 2 * np.ptp(z)
    sigma = np.asarray(average_stress(scene, _held(scene), volume=volume))
    assert sigma[2, 2] == pytest.approx(-4 * KN / A * ALPHA * DT, rel=1e-12)


def test_uniaxially_restrained_bar_carries_E_alpha_dT():
    # Periodic along z only: the ends cannot move apart, the sides are free. The
    # section expands by (1 + nu) alpha dT and sigma_zz = -E alpha dT, up to the
    # free surfaces' O(1/n^2) share (1.2 % at 4 x 4 cells).
    scene = heated(scenes.fcc_block(cells=(4, 4, 2), spacing=D, kn=KN, fixed="none",
                                    periodic=(False, False, True)))
    relaxed = dshaft.relax(scene, tol=1e-10)
    assert relaxed.converged
    volume = scene.config.n_bonds / 6 * D**3 / np.sqrt(2.0)
    sigma = np.asarray(average_stress(scene, relaxed.state, volume=volume))
    youngs = reference.fcc_youngs_100(KN, D)
    exact = -reference.fcc_restrained_thermal_stress(KN, D, ALPHA, DT, "uniaxial")
    assert exact == pytest.approx(-youngs * ALPHA * DT, rel=1e-14)
    assert sigma[2, 2] == pytest.approx(exact, rel=0.02)
    assert abs(sigma[0, 0]) < 1e-6 * abs(exact) and abs(sigma[1, 1]) < 1e-6 * abs(exact)
    # The lateral strain, a least-squares slope of u_x against x over every node
    # (2.8 % off at 4 x 4 cells, 1.3 % at 8 x 8: the free edges).
    x = scene.config.reference[:, 0]
    u_x = np.asarray(relaxed.state.displacement)[:, 0]
    slope = np.polyfit(x, u_x, 1)[0]
    assert slope == pytest.approx((1 + 1 / 3) * ALPHA * DT, rel=0.04)


@pytest.mark.parametrize("breakage", [True, False])
def test_free_body_heated_uniformly_expands_without_stress_or_cracks(breakage):
    # eps_max is half the thermal lengthening of a bond: breakage on the total
    # strain would break every bond. On the stencil path (no breakage) the
    # temperature is given per particle (uniform).
    delta = ALPHA * DT * D
    scene = scenes.fcc_block(cells=(3, 3, 3), spacing=D, kn=KN, fixed="none",
                             eps_max=0.5 * delta if breakage else None)
    dT = DT if breakage else np.full(scene.n_particles, DT)
    # Heated in two steps, each relaxed from the last: quasi-static (a sudden
    # heating's dynamic overshoot breaks corner bonds, as it would in a real body).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PerformanceWarning)
        for fraction in (0.5, 1.0):
            scene = heated(scene, ALPHA, fraction * dT)
            relaxed = dshaft.relax(scene, tol=1e-12)
            scene = scene.with_state(relaxed.state)
        kernel = make_simulator(scene.config, scene.params).backend.kernel
    assert kernel == ("generic" if breakage else "stencil")
    assert relaxed.converged
    assert bool(np.all(np.asarray(relaxed.state.bond_intact)))
    ref = scene.config.reference
    growth = np.ptp(relaxed.position, axis=0) / np.ptp(ref, axis=0) - 1
    np.testing.assert_allclose(growth, ALPHA * DT, rtol=1e-9)
    sigma = np.asarray(average_stress(scene, relaxed.state))
    assert np.abs(sigma).max() < 1e-9 * reference.fcc_youngs_100(KN, D) * ALPHA * DT


def test_breakage_sees_the_mechanical_strain():
    # Held at its length and cooled, a block's bonds are stretched by alpha |dT| L0
    # and break beyond eps_max; heated, they are compressed and hold.
    delta = ALPHA * DT * D
    base = dict(cells=(2, 2, 2), spacing=D, kn=KN, fixed="none",
                periodic=(True, True, True), eps_max=0.5 * delta)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PerformanceWarning)
        cooled = dshaft.run(heated(scenes.fcc_block(**base), ALPHA, -DT), n_steps=5)
        warm = dshaft.run(heated(scenes.fcc_block(**base), ALPHA, DT), n_steps=5)
    assert cooled.summary["bonds_broken"] == cooled.scene.config.n_bonds
    assert warm.summary["bonds_broken"] == 0


LATTICES = {
    "block": lambda **kw: scenes.fcc_block(cells=(3, 4, 3), spacing=D, kn=KN, **kw),
    "periodic": lambda **kw: scenes.fcc_block(cells=(2, 3, 2), spacing=D, kn=KN,
                                              periodic=(True, False, True), **kw),
    "cylinder": lambda **kw: cylinder(scenes.fcc_block(cells=(4, 4, 3), spacing=D,
                                                       kn=KN, fixed="bottom", **kw)),
}


@pytest.mark.parametrize("lattice,restitution", [
    ("block", 1.0), ("periodic", 0.5), ("cylinder", 0.5)])
def test_every_kernel_gives_the_same_forces_with_per_particle_dT(lattice, restitution):
    scene = LATTICES[lattice](restitution=restitution)
    rng = np.random.default_rng(3)
    scene = heated(scene, ALPHA * rng.uniform(0.5, 1.5, scene.config.n_bonds),
                   profile(scene))
    disp, vel = _random(scene, 5)
    disp = 1e-3 * disp  # small next to the thermal lengthening (1e-5 m)
    stencil, generic = _forces(scene, disp, vel, "stencil"), _forces(scene, disp, vel,
                                                                     "generic")
    _assert_same(stencil, generic)
    # The thermal term is really there: the same motion without it differs.
    cold = scene.with_params(temperature_change=0.0)
    assert float(jnp.abs(_forces(cold, disp, vel, "generic")[0].force
                         - generic[0].force).max()) > 0.1 * float(
                             jnp.abs(generic[0].force).max())


def test_packed_loop_matches_the_generic_loop():
    scene = LATTICES["cylinder"](restitution=0.5)
    scene = heated(scene, ALPHA, profile(scene, 1))
    out = {}
    for kernel in ("auto", "generic"):
        sim = make_simulator(scene.config, scene.params, kernel)
        params, state = prepare(scene, jnp.float64, sim)
        final, _ = jax.jit(lambda p, s, sim=sim: rollout(
            sim, lambda p, s: s.time, p, s, 4, 25, jnp.asarray(2e-6)))(params, state)
        out[sim.backend.describe()] = final
    fast, slow = out["stencil/packed"], out["generic/flat"]
    assert float(jnp.abs(slow.displacement).max()) > 1e-7
    for field in ("displacement", "velocity", "force"):
        b = getattr(slow, field)
        np.testing.assert_allclose(getattr(fast, field), b, rtol=0,
                                   atol=1e-12 * float(jnp.abs(b).max()))


def test_spring_reverse_pass_carries_the_thermal_strain():
    # The springs-only stencil has a hand-written VJP: the cotangents of kn, of the
    # thermal parameters (per bond, per particle: one array per bond family) and of
    # the displacements against autodiff of the generic law. (The scalar thermal
    # strain's cotangent: the run's gradient below.)
    scene = scenes.fcc_block(cells=(3, 2, 3), spacing=D, kn=KN,
                             periodic=(True, False, False))
    scene = heated(scene, ALPHA, profile(scene, 2))
    rng = np.random.default_rng(4)
    disp = jnp.asarray(rng.normal(0, 1e-6, scene.state.displacement.shape))
    weight = jnp.asarray(rng.normal(0, 1, disp.shape))
    params = cast(scene.params, jnp.float64)
    state = cast(scene.state, jnp.float64)
    alpha = jnp.asarray(ALPHA * rng.uniform(0.5, 1.5, scene.config.n_bonds))

    def grads(kernel):
        sim = make_simulator(scene.config, scene.params, kernel)

        def loss(kn, alpha, dT, d):
            p = dict(params, kn=kn, expansion=alpha, temperature_change=dT)
            f = sim.forces(p, state, d, d, None, 1e-5)
            stored = state._replace(displacement=d, elastic=f.elastic)
            e = sim.energies(p, stored, ("elastic",))["elastic"]
            return jnp.sum(weight * f.force) + 1e3 * e

        return jax.jit(jax.grad(loss, (0, 1, 2, 3)))(
            params["kn"], alpha, params["temperature_change"], disp)

    fast, slow = grads("stencil"), grads("generic")
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-10,
                                   atol=1e-12 * float(jnp.abs(b).max()))
    assert all(float(jnp.abs(b).max()) > 0 for b in slow)


# The damped variant (autodiff of the stencil's dashpot kernel, per-particle dT)
# compiles a second reverse pass (~60 s on 2 shared cores): slow.
@pytest.mark.parametrize("restitution,per_particle", [
    (1.0, False), pytest.param(0.5, True, marks=pytest.mark.slow)])
def test_gradient_through_a_run_matches_central_differences(restitution, per_particle):
    # d/d alpha and d/d s of the top's rise with dT = s (or s times a profile):
    # the springs-only stencil's hand-written VJP (scalar thermal strain), or
    # autodiff of the damped one.
    scene = scenes.fcc_block(cells=(2, 2, 3), spacing=D, kn=KN, fixed="bottom",
                             restitution=restitution)
    shape = jnp.asarray(profile(scene, 5) / DT) if per_particle else 1.0
    top = list(np.flatnonzero(scene.config.reference[:, 2]
                              > scene.config.reference[:, 2].max() - 0.25 * D))

    def lift(alpha, s):
        r = dshaft.run(heated(scene, alpha, s * shape), n_steps=120, dt=2e-6,
                       sample_every=40, receivers={"displacement": top})
        assert r.summary["backend"] == "stencil/packed"
        return jnp.sum(r.receivers["displacement"][-1, :, 2])

    g = jax.grad(lift, (0, 1))(ALPHA, DT)
    h_a, h_s = 1e-3 * ALPHA, 1e-3 * DT
    fd = [(lift(ALPHA + h_a, DT) - lift(ALPHA - h_a, DT)) / (2 * h_a),
          (lift(ALPHA, DT + h_s) - lift(ALPHA, DT - h_s)) / (2 * h_s)]
    assert float(lift(ALPHA, DT)) > 0
    np.testing.assert_allclose([float(x) for x in g], [float(x) for x in fd],
                               rtol=1e-7)


def test_bad_thermal_input_is_refused():
    scene = scenes.fcc_block(cells=(2, 2, 2))
    with pytest.raises(InputError, match=r"expansion=-1e-05 must be a finite number "
                                         r">= 0 1/K"):
        scene.with_params(expansion=-1e-5)
    per_bond = np.full(scene.config.n_bonds, ALPHA)
    per_bond[3] = -2.0
    with pytest.raises(InputError, match=r"expansion=-2\.0 must be"):
        scene.with_params(expansion=per_bond)
    with pytest.raises(InputError, match=r"expansion=nan"):
        scene.with_params(expansion=float("nan"))
    with pytest.raises(InputError, match=r"params\['temperature_change'\] has shape "
                                         r"\(3,\).*\(32,\) per particle"):
        scene.with_params(temperature_change=np.ones(3))
    with pytest.raises(InputError, match=r"temperature_change'\] has shape \(32, 3\)"):
        scene.with_params(temperature_change=np.ones((32, 3)))
    # A params dict edited by hand is refused by the run and the relaxation too.
    bad = Scene(scene.config, dict(scene.params, expansion=np.float64(-1.0)), scene.state)
    with pytest.raises(InputError, match="expansion=-1.0"):
        dshaft.run(bad, n_steps=2)
    with pytest.raises(InputError, match="expansion=-1.0"):
        dshaft.relax(bad)
