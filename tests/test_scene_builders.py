"""Input handling of the mechanics scene builders (``dshaft.scenes.simple``),
property-based: random valid arguments give scenes that run, and junk in any one
argument raises ``InputError`` unless it lies in that argument's documented domain
(then the scene is built with it and runs)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dshaft
from dshaft import scenes
from dshaft.errors import InputError, SimulationError
from dshaft.mechanics.driver import DEFAULT_SAFETY

PROPS = settings(max_examples=8, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])
JUNK = st.one_of(
    st.sampled_from([-1.0, 0.0, math.nan, math.inf, -math.inf, "abc", None, [1, 2],
                     {"a": 1}, -1e300, ()]),
    st.floats(max_value=-1e-9, allow_nan=False),
)


def _valid_chain():
    return st.builds(
        scenes.ball_chain, n_balls=st.sampled_from([2, 5]),
        spacing=st.floats(0.05, 2.0), mass=st.floats(0.1, 10.0),
        kn=st.floats(10.0, 1e6), restitution=st.floats(0.05, 1.0),
        impulse_velocity=st.floats(-3.0, 3.0))


def _valid_block():
    return st.builds(
        scenes.fcc_block, cells=st.sampled_from([(1, 1, 1), (2, 1, 2)]),
        spacing=st.floats(0.01, 0.5), density=st.floats(100.0, 1e4),
        kn=st.floats(1e3, 1e9), restitution=st.floats(0.05, 1.0),
        gravity=st.sampled_from([0.0, 9.81]), fixed=st.sampled_from(["bottom", "none"]))


def _valid_other():
    return st.one_of(
        st.builds(scenes.ball_stack, n_balls=st.sampled_from([2, 4]),
                  diameter=st.floats(0.1, 2.0), mass=st.floats(0.1, 10.0),
                  kn=st.floats(100.0, 1e5), restitution=st.floats(0.05, 1.0)),
        st.builds(scenes.binary_collision, radius=st.floats(1e-3, 0.1),
                  velocity=st.floats(0.01, 5.0), restitution=st.floats(0.05, 1.0)),
    )


@PROPS
@given(st.one_of(_valid_chain(), _valid_block(), _valid_other()))
def test_random_valid_scenes_run(scene):
    result = dshaft.run(scene, n_steps=20)
    assert result.summary["n_steps"] == 20 and len(result.times) == 21
    assert result.dt == pytest.approx(DEFAULT_SAFETY * result.critical_dt)
    assert float(result.final.time) == pytest.approx(20 * result.dt)
    assert np.all(np.isfinite(np.asarray(result.final.position)))
    assert np.all(np.isfinite(np.asarray(result.energy["total"])))


VALID_ARGS = {
    "ball_stack": dict(n_balls=3, diameter=1.0, mass=1.0, kn=1e3, restitution=0.5,
                       gravity=9.81),
    "ball_chain": dict(n_balls=3, spacing=1.0, mass=1.0, kn=1e3, restitution=0.5,
                       impulse_velocity=1.0),
    "fcc_block": dict(cells=(1, 1, 1), spacing=0.1, density=1000.0, kn=1e6, ks=0.0,
                      restitution=1.0, gravity=0.0, fixed="bottom", orientation="100"),
    "binary_collision": dict(radius=0.01, density=2500.0, velocity=1.0,
                             contact="hertz", youngs=7e10, poisson=0.2,
                             restitution=1.0),
}


def _in_domain(key, value, n_particles) -> bool:
    """Whether ``value`` is a valid ``key`` argument although it was drawn as junk:
    the domains the builders document (any finite impulse, gravity and ks >= 0,
    -1 < poisson < 0.5, fixed None or node indices)."""
    finite = isinstance(value, float) and math.isfinite(value)
    if key == "impulse_velocity":
        return finite
    if key in ("gravity", "ks"):
        return finite and value >= 0
    if key == "poisson":
        return finite and -1 < value < 0.5
    if key == "fixed":
        index = np.asarray([] if value is None else value, float).reshape(-1)
        return (isinstance(value, (float, list, tuple)) or value is None) and bool(
            np.all((index == np.round(index)) & (index >= 0) & (index < n_particles)))
    return False


@PROPS
@given(builder=st.sampled_from(sorted(VALID_ARGS)), data=st.data())
def test_random_invalid_builder_arguments_raise_input_error(builder, data):
    args = dict(VALID_ARGS[builder])
    n_particles = getattr(scenes, builder)(**args).n_particles
    key = data.draw(st.sampled_from(sorted(args)))
    value = data.draw(JUNK)
    args[key] = value
    if not _in_domain(key, value, n_particles):
        with pytest.raises(InputError, match=key):
            getattr(scenes, builder)(**args)
        return
    scene = getattr(scenes, builder)(**args)
    if key in scene.params:
        assert float(scene.params[key]) == value
    if key == "impulse_velocity" and abs(value) > 1e100:
        return  # the state overflows float64: see test_overflowing_impulse_...
    result = dshaft.run(scene, n_steps=2)
    assert np.all(np.isfinite(np.asarray(result.final.position)))


def test_overflowing_impulse_is_refused_by_the_run():
    """A finite but absurd impulse builds; its run names the overflow."""
    scene = scenes.ball_chain(**dict(VALID_ARGS["ball_chain"], impulse_velocity=-1e300))
    with pytest.raises(SimulationError, match="velocity of particle 1 is not finite"):
        dshaft.run(scene, n_steps=2)
