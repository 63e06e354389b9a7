"""Dynamic relaxation (``dshaft.mechanics.relaxation``, ``dshaft.relax``): the three
methods reach the stack's static solution (seed Fig. 5.8), adaptive beats viscous
damping, bad input is refused."""

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError

M, G, KN = 1.5708, 9.81, 4000.0
TOP = 8.0 - 36.0 * M * G / KN  # every contact carries the weight above it


@pytest.mark.parametrize("method,scene_e",
                         [("adaptive", 1.0), ("viscous", 0.2), ("local", 1.0)])
def test_stack_relaxes_to_the_static_solution(method, scene_e):
    scene = dshaft.scenes.ball_stack(restitution=scene_e)
    relaxed = dshaft.relax(scene, method=method, tol=1e-7, max_iterations=200_000)
    assert relaxed.converged and relaxed.residual <= 1e-7
    assert relaxed.position[8, 2] == pytest.approx(TOP, abs=1e-6)
    assert relaxed.history.shape == (relaxed.iterations,)
    assert relaxed.history[-1] == pytest.approx(relaxed.residual)


@pytest.mark.parametrize("method,scene_e,iterations", [
    # float64 needs 123 iterations to 1e-7; float32 stays above 1e-5 for 200 000.
    pytest.param("adaptive", 1.0, 5_000, marks=pytest.mark.xfail(
        strict=True, reason="float32 adaptive DR stalls near a residual of 1e-4")),
    ("viscous", 0.2, 5_000), ("local", 1.0, 60_000)])
def test_stack_relaxes_in_float32(method, scene_e, iterations):
    scene = dshaft.scenes.ball_stack(restitution=scene_e)
    relaxed = dshaft.relax(scene, method=method, tol=1e-5, max_iterations=iterations,
                           dtype="float32")
    assert relaxed.position.dtype == np.float32
    assert relaxed.position[8, 2] == pytest.approx(TOP, abs=1e-5)
    assert relaxed.converged and relaxed.residual <= 1e-5


def test_adaptive_beats_viscous_on_the_stack():
    viscous = dshaft.relax(dshaft.scenes.ball_stack(restitution=0.2), method="viscous")
    adaptive = dshaft.relax(dshaft.scenes.ball_stack(), method="adaptive")
    assert viscous.iterations / adaptive.iterations >= 3


def test_adaptive_beats_viscous_on_a_block_fast_variant():
    common = dict(cells=(5, 5, 5), spacing=0.05, kn=1e7, gravity=9.81, fixed="bottom")
    a = dshaft.relax(dshaft.scenes.fcc_block(**common), method="adaptive", tol=1e-4)
    v = dshaft.relax(dshaft.scenes.fcc_block(restitution=0.2, **common),
                     method="viscous", tol=1e-4)
    assert a.converged and v.converged
    assert v.iterations / a.iterations >= 4
    # Equilibrium: every free node's resultant is tiny next to its weight.
    free = ~np.asarray(dshaft.scenes.fcc_block(**common).config.fixed)
    weight = float(dshaft.scenes.fcc_block(**common).params["mass"]) * 9.81
    assert np.max(np.abs(np.asarray(a.state.force)[free])) < 1e-3 * weight


def test_bad_relax_input():
    scene = dshaft.scenes.ball_stack()
    with pytest.raises(InputError, match="method"):
        dshaft.relax(scene, method="fast")
    with pytest.raises(InputError, match="tol"):
        dshaft.relax(scene, tol=0.0)
    with pytest.raises(InputError, match="viscous"):
        dshaft.relax(scene, method="adaptive", restitution=0.2)


def test_relax_reads_a_scene_models_engine_params():
    # a shaft in soil keeps its numbers in its model (Material, SoilLayer): the
    # time step and the simulator must see the engine's arrays (mass, kn, ...)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        shaft = dshaft.scenes.shaft_wave(length=0.6, diameter=0.6, spacing=0.1,
                                         soil=[])
    relaxed = dshaft.relax(shaft, tol=1e-6, max_iterations=100)
    assert relaxed.converged
