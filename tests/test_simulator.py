"""make_simulator: which kernel and loop a scene gets, and why; every path agrees."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft import scenes
from dshaft.errors import InputError
from dshaft.mechanics.driver import prepare
from dshaft.mechanics.simulator import PerformanceWarning, make_simulator

BASE = dict(cells=(2, 2, 2), spacing=0.05, kn=1e7)


def _backend(scene, kernel="auto"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PerformanceWarning)
        return make_simulator(scene.config, scene.params, kernel).backend


def test_regular_block_takes_the_packed_stencil():
    b = _backend(scenes.fcc_block(**BASE))
    assert (b.kernel, b.loop, b.reason) == ("stencil", "packed", "")
    assert b.describe() == "stencil/packed"


@pytest.mark.parametrize("kwargs,reason", [
    (dict(orientation="111"), "orientation"),
    (dict(ks=1e6), "shear springs"),
    (dict(eps_max=1e-3), "breakage"),
])
def test_blocks_off_the_fast_path_name_the_reason_and_warn(kwargs, reason):
    scene = scenes.fcc_block(**dict(BASE, cells=(2, 2, 3)), **kwargs)
    with pytest.warns(PerformanceWarning, match=reason):
        sim = make_simulator(scene.config, scene.params)
    assert sim.backend.kernel == "generic" and reason in sim.backend.reason
    # Told once: the simulator is built once per layout.
    with warnings.catch_warnings():
        warnings.simplefilter("error", PerformanceWarning)
        assert make_simulator(scene.config, scene.params) is sim


def test_per_bond_stiffness_stays_on_the_fast_path():
    # (tests/test_heterogeneous.py checks that it agrees with the generic path)
    scene = scenes.fcc_block(**BASE)
    per_bond = scene.with_params(kn=np.full(scene.config.n_bonds, 1e7))
    with warnings.catch_warnings():
        warnings.simplefilter("error", PerformanceWarning)
        r = dshaft.run(per_bond, n_steps=3, dt=1e-6)
    assert r.summary["backend"] == "stencil/packed"
    assert "backend_reason" not in r.summary


def test_scenes_that_are_no_lattice_block_stay_generic_quietly():
    with warnings.catch_warnings():
        warnings.simplefilter("error", PerformanceWarning)
        for scene in (scenes.ball_chain(10), scenes.ball_stack()):
            b = make_simulator(scene.config, scene.params).backend
            assert b.kernel == "generic" and b.reason


def test_an_incomplete_bond_table_is_not_a_lattice():
    cfg = scenes.fcc_block(**BASE).config
    cut = dataclasses.replace(cfg, bond_i=cfg.bond_i[1:], bond_j=cfg.bond_j[1:],
                              bond_vector=cfg.bond_vector[1:])
    scene = dshaft.Scene(cut, scenes.fcc_block(**BASE).params, None)
    assert "nearest-neighbour" in _backend(scene).reason


def test_stencil_with_contacts_keeps_particle_arrays():
    cfg = scenes.fcc_block(**BASE).config
    scene = dshaft.Scene(dataclasses.replace(cfg, contact="linear"),
                         scenes.fcc_block(**BASE).params, None)
    b = _backend(scene)
    assert (b.kernel, b.loop) == ("stencil", "flat") and "contacts" in b.reason


def test_kernel_argument():
    scene = scenes.fcc_block(**BASE)
    assert _backend(scene, "generic").kernel == "generic"
    with pytest.raises(InputError, match="stencil.*shear"):
        make_simulator(scenes.fcc_block(ks=1e6, **BASE).config, scene.params, "stencil")
    with pytest.raises(InputError, match="kernel="):
        make_simulator(scene.config, scene.params, "fast")


def _random_block(seed=3, **kwargs):
    scene = scenes.fcc_block(**dict(dict(cells=(3, 3, 3), spacing=0.05, kn=1e7,
                                         restitution=0.6), **kwargs))
    rng = np.random.default_rng(seed)
    vel = rng.normal(0, 0.1, scene.state.velocity.shape)
    return scene.with_state(scene.state._replace(velocity=vel))


def test_runs_agree_on_every_path():
    scene = _random_block()
    scene = scenes.with_load(scene, "half_sine", "top", amplitude=5.0, duration=2e-4)
    runs = {k: dshaft.run(scene, n_steps=200, sample_every=10, kernel=k,
                          receivers={"position": [0, 50]}) for k in ("auto", "generic")}
    fast, slow = runs["auto"], runs["generic"]
    assert fast.summary["backend"] == "stencil/packed"
    assert slow.summary["backend"] == "generic/flat"
    np.testing.assert_allclose(fast.final.position, slow.final.position, atol=1e-13)
    for term in ("total", "dissipated", "elastic", "external"):
        np.testing.assert_allclose(fast.energy[term], slow.energy[term], rtol=1e-10)
    assert float(fast.energy["dissipated"][-1]) > 0
    # The final state carries the full stored energy on every path.
    assert float(fast.final.state.elastic) == pytest.approx(
        float(slow.final.state.elastic), rel=1e-10)
    assert float(fast.final.state.elastic) > 0


# Slow (25 s: the gradient of a whole ``dshaft.run`` on the stencil path compiles
# for 20 s). The fast variants that stay: tests/test_integrator.py::
# test_gradient_through_the_packed_loop_matches_the_generic_loop (the same scene and
# loss through the packed loop against the generic one), tests/test_stencil.py::
# test_spring_reverse_pass_matches_generic (the elastic energy's reverse pass) and
# tests/test_shaft_wave.py::test_gradients_match_central_differences (jax.grad of a
# ``dshaft.run`` on the stencil path against central differences).
@pytest.mark.slow
def test_gradient_through_a_run_agrees_on_every_path():
    scene = scenes.fcc_block(cells=(2, 2, 3), spacing=0.1, kn=1e6, fixed="bottom")
    scene = scenes.with_load(scene, "half_sine", "top", direction=(0, 0, -1),
                             amplitude=1.0, duration=2e-3)

    def loss(kn, kernel):
        res = dshaft.run(scene.with_params(kn=kn), n_steps=60, dt=5e-5, kernel=kernel,
                         receivers={"velocity": [0]}, sample_every=20)
        return jnp.sum(res.final.displacement**2) + res.energy["elastic"][-1]

    fast = jax.value_and_grad(loss)(1e6, "auto")
    slow = jax.value_and_grad(loss)(1e6, "generic")
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-10)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-9)


def test_stencil_bonds_with_contacts_agree_with_generic():
    # Stencil bonds on particle arrays (the flat loop) plus unbonded contacts.
    base = _random_block(seed=7, cells=(2, 2, 2))
    cfg = dataclasses.replace(base.config, contact="linear")
    scene = dshaft.Scene(cfg, base.params, base.state)
    out = {}
    for kernel in ("auto", "generic"):
        sim = make_simulator(cfg, scene.params, kernel)
        params, state = prepare(scene, jnp.float64, sim)
        step = jax.jit(sim.step)
        for _ in range(20):
            state = step(params, state, jnp.asarray(1e-6))
        # (jitted: the stencil's energies op by op take 3 s, compiled 0.5 s)
        out[kernel] = (state, jax.jit(sim.energies)(params, state))
    (a, ea), (b, eb) = out["auto"], out["generic"]
    np.testing.assert_allclose(a.displacement, b.displacement, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ea["elastic"], eb["elastic"], rtol=1e-11)
