"""The mechanics builders: bad input, parameter names, and flags their params switch on."""

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.mechanics.terms import scene_params


@pytest.mark.parametrize("builder,kwargs,match", [
    ("ball_stack", {"mass": -1.0}, "mass"),
    ("ball_stack", {"kn": 0.0}, "kn"),
    ("ball_chain", {"restitution": 1.5}, "restitution"),
    ("ball_chain", {"restitution": 0.0}, "restitution"),
    ("fcc_block", {"spacing": 0.0}, "spacing"),
    ("fcc_block", {"fixed": "botom"}, "bottom"),
    ("binary_collision", {"poisson": 0.5}, "poisson"),
    ("binary_collision", {"contact": "linear"}, "kn"),
])
def test_bad_builder_input(builder, kwargs, match):
    with pytest.raises(InputError, match=match):
        getattr(dshaft.scenes, builder)(**kwargs)


def test_with_params_suggests_the_closest_name():
    with pytest.raises(InputError, match="did you mean 'kn'"):
        dshaft.scenes.ball_chain().with_params(kn_=1.0)


def test_undamped_scene_compiles_no_dashpots_until_damping_is_set():
    scene = dshaft.scenes.ball_chain(restitution=1.0)
    assert not scene.config.dashpots
    damped = scene.with_params(damping=0.1)
    assert damped.config.dashpots and not scene.config.dashpots
    # A parameter that switches nothing on keeps the very same config.
    assert scene.with_params(kn=5000.0).config is scene.config


def test_builders_fill_every_schema_parameter():
    expected = set(scene_params())
    for scene in (dshaft.scenes.ball_chain(5), dshaft.scenes.ball_stack(),
                  dshaft.scenes.fcc_block(cells=(1, 1, 1)),
                  dshaft.scenes.binary_collision()):
        assert set(scene.params) == expected
        assert scene.params["loads"] == []
    block = dshaft.scenes.fcc_block(cells=(1, 1, 1))
    assert float(block.params["eps_max"]) == np.inf and float(block.params["ks"]) == 0.0
