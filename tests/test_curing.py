"""Curing stress (``dshaft.coupling``, ``dshaft.scenes.curing_shaft``, ``dshaft.design``):
the quasi-static operator against the engine's bond law, CG and its implicit
gradient, the restrained bar's crack time, cracks that stay, the scene's summary
and files, bad input, and gradients against finite differences."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.coupling import curing as cc
from dshaft.coupling import laws, statics
from dshaft.coupling.run import curing_history
from dshaft.design import design_function
from dshaft.errors import InputError
from dshaft.mechanics.config import initial_state
from dshaft.mechanics.simulator import make_simulator
from dshaft.thermal import Mix, Soil
from dshaft.validation import curing as vc


def _frame(scene) -> statics.Frame:
    c = scene.config
    unit = c.bond_vector / np.linalg.norm(c.bond_vector, axis=1)[:, None]
    mask = np.where(c.fixed[:, None], 0.0, np.ones((c.n_particles, 3)))
    return statics.Frame(c.bond_i, c.bond_j, unit, c.lattice_spacing, mask)


def test_operator_is_the_engine_bond_law_linearised():
    block = dshaft.scenes.fcc_block(cells=(2, 2, 2), spacing=0.05, kn=1e7, fixed="none")
    rng = np.random.default_rng(3)
    kn = rng.uniform(0.5e7, 2e7, block.config.n_bonds)
    block = block.with_params(kn=kn)
    sim = make_simulator(block.config, block.params, kernel="generic")
    n = block.config.n_particles
    state = jax.tree_util.tree_map(jnp.asarray, initial_state(n, block.config.n_bonds))
    params = jax.tree_util.tree_map(jnp.asarray, block.params)
    zero = jnp.zeros((n, 3))

    def force(u):
        return sim.forces(params, state, u, zero, None, 1e-6).force

    v = jnp.asarray(rng.normal(size=(n, 3))) * 1e-6
    _, tangent = jax.jvp(force, (zero,), (v,))
    frame = _frame(block)
    kv = statics.nodal(frame, -jnp.asarray(kn) * statics.elongation(frame, v))  # K v
    np.testing.assert_allclose(np.asarray(kv), -np.asarray(tangent), rtol=1e-9,
                               atol=1e-12 * float(np.abs(tangent).max()))


def _bar_frame_and_stiffness():
    config = vc.bar_config()
    law = {k: jnp.asarray(v) for k, v in vc.LAW.items()}
    k = cc.bond_stiffness(config, law, jnp.full(config.n_particles, 0.6))
    return config, k


def test_cg_solves_and_its_gradient_matches_finite_differences():
    config, k = _bar_frame_and_stiffness()
    frame = config.frame
    b = jnp.asarray(np.random.default_rng(1).normal(size=(frame.n_nodes, 3))) * 1e3
    out = statics.solve(frame, k, b, 1e-12, 5000)
    kx = statics.nodal(frame, -k * statics.elongation(frame, out.displacement))
    free = jnp.asarray(frame.mask)
    np.testing.assert_allclose(np.asarray(kx * free), np.asarray(b * free),
                               atol=1e-9 * float(jnp.abs(b).max()))
    assert float(out.residual) <= 1e-12

    weights = jnp.asarray(np.random.default_rng(2).normal(size=(frame.n_nodes, 3)))

    def energy(scale):
        x = statics.solve(frame, k * scale, b, 1e-13, 5000).displacement
        return jnp.sum(weights * x) * 1e6

    g = float(jax.grad(energy)(1.3))
    h = 1e-5
    fd = (float(energy(1.3 + h)) - float(energy(1.3 - h))) / (2 * h)
    assert abs(g - fd) <= 1e-6 * abs(fd)


def test_restrained_bar_cracks_when_stress_meets_strength():
    times, stress, crack = vc.bar_history(1.0, 120.0)
    reference = vc.reference_crack_time()
    assert crack is not None and abs(crack - reference) <= 1.0
    # compression while heating, tension on cooling
    assert stress[np.argmin(np.abs(times - 20.0))] < 0 < stress[-1]


def test_cracks_stay_broken_and_carry_nothing():
    config = vc.bar_config()
    law = {k: jnp.asarray(v) for k, v in vc.LAW.items()}
    n = config.n_particles
    carry = cc.initial_carry(config, law, jnp.zeros(n), jnp.zeros(n), jnp.float64)
    step = jax.jit(lambda c, t, a: cc.mechanics_step(config, law, c, t, a,
                                                     jnp.asarray(1e-12), 5000))
    broken_before = np.zeros(config.n_bonds, bool)
    cracked_at = None
    # the bar's history, then reheated: its cracks do not heal
    hours = list(np.arange(2.0, 60.0, 2.0)) + [62.0, 64.0]
    for t in hours:
        rise = vc.temperature_rise(t) if t < 60 else 30.0
        carry, obs = step(carry, jnp.full(n, float(rise)), jnp.full(n,
                                                                    float(vc.hydration(t))))
        broken = np.asarray(carry.broken)
        assert np.all(broken >= broken_before)
        assert np.all(np.asarray(carry.tension)[broken] == 0.0)
        if broken.any() and cracked_at is None:
            cracked_at = t
        broken_before = broken
    assert cracked_at is not None and broken_before.any()


def _small_shaft(**kwargs):
    args = dict(length=1.5, diameter=0.9, spacing=0.15, mix=Mix(binder=300),
                soil=Soil(extent=0.6, depth_below_toe=0.6, temperature=20.0),
                air_temperature=20.0, placement_temperature=22.0,
                interface_strength=1e7)
    args.update(kwargs)
    return dshaft.scenes.curing_shaft(**args)


def test_curing_shaft_summary_fields_and_file(tmp_path):
    scene = _small_shaft(air_temperature=5.0, placement_temperature=30.0)
    path = tmp_path / "curing.h5"
    result = dshaft.run(scene, duration=16 * 3600.0, sample_every=4 * 3600.0,
                        dt=120.0, output=path)
    s = result.summary
    for key in ("peak_cracking_index", "cracked", "first_crack_time_h", "broken_bonds",
                "max_temperature_difference_C", "rule_20C_passed"):
        assert key in s
    assert set(s["peak_cracking_index"]) == {"value", "time_h", "position"}
    assert s["cracked"] == (s["broken_bonds"] > 0)
    assert (s["first_crack_time_h"] is None) == (not s["cracked"])
    assert s["rule_20C_passed"] == (s["max_temperature_difference_C"] <= 20.0)
    loaded = dshaft.load(path)
    cracks = loaded.fields["cracks"]
    assert len(cracks["time"]) == s["broken_bonds"] + s["interface_debonded_bonds"]
    assert cracks["position"].shape == (len(cracks["time"]), 3)
    index = loaded.fields["cracking_index"]
    assert index["centre"].shape == (s["n_intervals"] + 1,)
    assert index["history"].shape == (s["n_intervals"] + 1, scene.config.n_particles)
    assert loaded.summary["broken_bonds"] == s["broken_bonds"]


@pytest.mark.parametrize("field,value,words", [
    ("set_degree", 1.2, "set_degree"), ("set_degree", 0.0, "set_degree"),
    ("expansion", -1e-5, "expansion"), ("tensile_strength", -2e6, "tensile_strength"),
    ("strength_exponent", 0.0, "strength_exponent"),
])
def test_bad_law_parameters_are_named(field, value, words):
    with pytest.raises(InputError, match=words):
        _small_shaft(**{field: value})
    scene = _small_shaft()
    with pytest.raises(InputError, match=words):
        scene.with_params(**{field: value})


def test_unknown_law_parameter_is_named():
    with pytest.raises(InputError, match="set_dgree"):
        _small_shaft(set_dgree=0.2)


def test_gradient_of_a_smooth_functional_matches_finite_differences():
    scene = _small_shaft()
    history = curing_history(scene, 3, 4 * 3600.0, 120.0)
    nodes = np.flatnonzero(scene.config.concrete)[:40]

    def smooth(expansion):
        params = dict(scene.params, expansion=expansion)
        index, broken, _ = history(params, scene.state)
        return jnp.sum(index[-1, nodes] ** 2)

    g = float(jax.grad(smooth)(1e-5))
    h = 1e-8
    fd = (float(smooth(1e-5 + h)) - float(smooth(1e-5 - h))) / (2 * h)
    assert abs(g - fd) <= 1e-5 * abs(fd)


@pytest.mark.slow
def test_gradient_of_peak_index_matches_finite_differences():
    scene = _small_shaft()
    fn = design_function(scene, duration=24 * 3600.0, sample_every=4 * 3600.0, dt=120.0)
    base = {"binder": 300.0, "w_cm": 0.42, "fly_ash": 0.1,
            "placement_temperature": 22.0, "soil_temperature": 20.0}
    assert int(fn(base).broken) == 0
    grad = jax.jit(jax.grad(lambda v: fn(v).peak_index))(base)
    peak = jax.jit(lambda v: fn(v).peak_index)
    steps = {"binder": 0.05, "w_cm": 5e-5, "fly_ash": 5e-5,
             "placement_temperature": 2e-3, "soil_temperature": 2e-3}
    for name, h in steps.items():
        up, down = dict(base), dict(base)
        up[name] += h
        down[name] -= h
        fd = (float(peak(up)) - float(peak(down))) / (2 * h)
        assert abs(float(grad[name]) - fd) <= 0.02 * abs(fd), name


def test_bond_area_turns_uniaxial_stress_into_bond_tension():
    d = 0.05
    # the 8 bonds of a node with a z component carry sigma A under sigma_zz
    # (equilibrium of a z cut: 8 bonds x n_z^2 = 4 per cell volume d^3/sqrt 2)
    sigma = 1e6
    tension = sigma * laws.bond_area(d)
    stress = 8 * tension * d * 0.5 / (2 * d**3 / np.sqrt(2.0))
    assert stress == pytest.approx(sigma)


def test_lattice_moduli_give_youngs_modulus_and_poisson_along_z():
    c = cc.lattice_moduli(0.2)
    compliance = np.linalg.inv(c)
    assert 1.0 / compliance[2, 2] == pytest.approx(1.0)
    assert -compliance[0, 2] / compliance[2, 2] == pytest.approx(0.2)


@pytest.mark.parametrize("shear", [False, True])
def test_node_stress_is_exact_for_a_homogeneous_state(shear):
    config = vc.bar_config()
    strain = np.diag([2e-5, -1e-5, 5e-5])
    nodes = np.arange(config.n_particles)  # every node, free faces' included
    if shear:  # not mirror-symmetric: nodes off the mirror planes and the ends
        strain = strain + np.array([[0, 1e-6, -3e-6], [1e-6, 0, 4e-6], [-3e-6, 4e-6, 0]])
        count = np.bincount(np.concatenate([config.frame.bond_i, config.frame.bond_j]),
                            minlength=config.n_particles)
        nodes = np.flatnonzero((count == 12) & (config.share == 1.0))
        assert nodes.size
    n = config.frame.unit
    stretch = np.einsum("bi,ij,bj->b", n, strain, n)
    tension = config.unit_stiffness * config.frame.length * stretch * 30e9
    sigma = np.asarray(cc.node_stress(config, jnp.asarray(tension),
                                      jnp.zeros(config.n_bonds, bool)))[nodes]
    eng = np.array([strain[0, 0], strain[1, 1], strain[2, 2], 2 * strain[1, 2],
                    2 * strain[0, 2], 2 * strain[0, 1]])
    v = 30e9 * cc.lattice_moduli(0.2) @ eng
    expected = np.array([[v[0], v[5], v[4]], [v[5], v[1], v[3]], [v[4], v[3], v[2]]])
    np.testing.assert_allclose(sigma, np.broadcast_to(expected, sigma.shape),
                               rtol=1e-5, atol=1e-5 * np.abs(expected).max())


def test_frame_mask_holds_mirror_planes_and_supports():
    scene = _small_shaft()
    c = scene.config
    pos = c.position
    on_x0 = np.isclose(pos[:, 0], 0.0)
    assert np.all(c.frame.mask[on_x0, 0] == 0.0)
    in_plane = on_x0[c.frame.bond_i] & on_x0[c.frame.bond_j]
    assert np.all(c.weight[in_plane] == 0.5) and np.all(c.weight[~in_plane & ~(
        np.isclose(pos[c.frame.bond_i, 1], 0) & np.isclose(pos[c.frame.bond_j, 1], 0))]
        == 1.0)
    assert dataclasses.is_dataclass(c)


def test_safeguarded_newton_finds_the_root_inside_the_bracket():
    from dshaft.design import _safeguarded_newton

    calls = []

    def evaluate(x):  # g = x^3 - 2 on [0, 3]
        calls.append(x)
        return x**3 - 2.0, 3 * x**2

    x, ok = _safeguarded_newton(evaluate, 0.0, 3.0, 1e-9)
    assert ok and x == pytest.approx(2 ** (1 / 3), rel=1e-6) and len(calls) <= 12
    x, ok = _safeguarded_newton(lambda x: (x + 1.0, 1.0), 0.0, 3.0, 1e-9)
    assert not ok and x == 0.0  # no root: the bound nearest to g <= 0


def test_placement_rejects_bad_bounds_and_margin():
    from dshaft.design import placement

    scene = _small_shaft()
    with pytest.raises(InputError, match="bounds"):
        placement(scene, bounds=(30.0, 10.0))
    with pytest.raises(InputError, match="margin"):
        placement(scene, margin=0.5)
    with pytest.raises(InputError, match="bounds"):
        placement(scene, variable="expansion")


@pytest.mark.slow
def test_placement_meets_its_target_index():
    from dshaft.design import placement

    scene = _small_shaft(air_temperature=10.0)
    answer = placement(scene, duration=24 * 3600.0, sample_every=4 * 3600.0,
                       bounds=(10.0, 40.0), limit=0.5, margin=1.0, tol=0.01)
    assert answer.converged
    last = answer.evaluations[-1]
    assert abs(last[1] - 0.5) <= 0.01 and last[0] == pytest.approx(answer.value)


def test_curing_cracks_become_broken_bonds_of_a_wave_scene():
    import types
    import warnings

    from dshaft.coupling.transfer import with_cracks

    curing = _small_shaft()
    c = curing.config
    # three concrete bonds of the quarter model, as a run's crack list gives them
    bonds = np.flatnonzero(c.kind == cc.CONCRETE)[[5, 50, 120]]
    mid = 0.5 * (c.position[c.frame.bond_i[bonds]] + c.position[c.frame.bond_j[bonds]])
    result = types.SimpleNamespace(scene=curing, fields={"cracks": {
        "position": (mid, "m"), "kind": (np.full(3, cc.CONCRETE), "")}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wave = dshaft.scenes.shaft_wave(length=1.5, diameter=0.9, spacing=0.15,
                                        soil=[])
    cracked, info = with_cracks(wave, result)
    broken = ~np.asarray(cracked.state.bond_intact)
    assert info["matched"] == broken.sum() > 0
    # mirrored into the four quadrants: every broken bond's midpoint is a crack's
    # image, moved by the parity shift
    wmid = 0.5 * (wave.config.reference[wave.config.bond_i]
                  + wave.config.reference[wave.config.bond_j])[broken]
    images = np.concatenate([mid * s for s in ([1, 1, 1], [-1, 1, 1], [1, -1, 1],
                                               [-1, -1, 1])]) + [0, 0, info["shift_m"]]
    dist = np.min(np.linalg.norm(wmid[:, None] - images[None], axis=2), axis=1)
    assert np.all(dist < 1e-9)
    with pytest.raises(InputError, match="spacing"):
        with_cracks(wave, result, spacing=0.1)


def test_autogenous_shrinkage_of_a_restrained_bar_against_quadrature():
    from scipy.integrate import quad

    eps = 1e-4
    law = dict(vc.LAW, autogenous_shrinkage=eps, expansion=0.0)
    times, stress, _ = vc.bar_history(0.25, 30.0, law=law)

    def rate(t):  # E(alpha) d(eps_as x)/dt, x = (alpha - alpha_0)/(1 - alpha_0)
        a = float(vc.hydration(t))
        dadt = a * vc.HISTORY["tau_h"] / t**2  # beta = 1
        x = (a - law["set_degree"]) / (1 - law["set_degree"])
        return law["modulus"] * np.sqrt(max(x, 0.0)) * eps * dadt / (
            1 - law["set_degree"]) if x > 0 else 0.0

    t_set = vc.HISTORY["tau_h"] / -np.log(law["set_degree"] / vc.HISTORY["alpha_u"])
    eta = vc.elastic_factor()
    ref = eta * quad(rate, t_set, 30.0, limit=200)[0]
    assert stress[-1] > 0  # a restrained bar that shrinks is pulled
    assert stress[-1] == pytest.approx(ref, rel=5e-3)
