"""TOML scene files (``dshaft.scenes.files``): a valid file read back, errors that
name the key (with a suggestion), and random documents that either parse into a
runnable scene or raise ``InputError``."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dshaft
from dshaft.errors import InputError
from dshaft.scenes.files import RUN_KEYS, read_scene_file, scene_from_dict

MECH_BUILDERS = ("ball_stack", "ball_chain", "fcc_block", "binary_collision")


def test_scene_file_is_read_into_a_scene_and_run_arguments(tmp_path):
    path = tmp_path / "stack.toml"
    path.write_text(
        '[scene]\nbuilder = "ball_stack"\nn_balls = 5\nkn = 2000.0\n'
        '[run]\nduration = 1.0\nreceivers = { velocity = [4] }\n'
    )
    scene, run = read_scene_file(path)
    assert scene.config.builder == "ball_stack" and scene.n_particles == 5
    assert float(scene.params["kn"]) == 2000.0
    assert run == {"duration": 1.0, "receivers": {"velocity": [4]}}


def test_unreadable_scene_files_raise_input_error(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_scene_file(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text('[scene\nbuilder = "x"\n')
    with pytest.raises(InputError, match="not valid TOML"):
        read_scene_file(tmp_path / "bad.toml")


@pytest.mark.parametrize("doc,match", [
    ({"scene": {"builder": "ball_stack", "n_bals": 9}}, "did you mean 'n_balls'"),
    ({"scene": {"builder": "ball_stak"}}, "did you mean 'ball_stack'"),
    ({"scene": {"builder": "ball_stack"}, "run": {"duraton": 1.0}},
     "did you mean 'duration'"),
    ({"scene": {"builder": "ball_stack"}, "runn": {}}, "did you mean 'run'"),
    ({"scene": {"n_balls": 3}}, "builder"),
    ({"scene": {"builder": "ball_stack", "kn": -1.0}}, "kn"),
])
def test_toml_errors_name_the_key(doc, match):
    with pytest.raises(InputError, match=match):
        scene_from_dict(doc)


def test_toml_valid_document_runs():
    doc = {"scene": {"builder": "ball_chain", "n_balls": 4, "restitution": 0.5},
           "run": {"n_steps": 5}}
    scene, run = scene_from_dict(doc)
    result = dshaft.run(scene, **run)
    assert result.summary["n_steps"] == 5
    assert len(result.times) == 6


# --- random documents -------------------------------------------------------------

# Valid arguments of each mechanics builder (the keys random documents draw from).
BUILDER_KEYS = {
    "ball_stack": ("n_balls", "diameter", "mass", "kn", "restitution", "gravity"),
    "ball_chain": ("n_balls", "spacing", "mass", "kn", "restitution",
                   "impulse_velocity"),
    "fcc_block": ("cells", "spacing", "density", "kn", "ks", "restitution", "gravity",
                  "fixed", "orientation"),
    "binary_collision": ("radius", "density", "velocity", "contact", "youngs",
                         "poisson", "restitution"),
}


def _toml_value():
    return st.one_of(
        st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6), st.booleans(),
        st.lists(st.integers(-2, 4), max_size=4),
        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    )


def _toml_doc():
    keys = sorted({k for args in BUILDER_KEYS.values() for k in args}) + ["bogus"]
    scene = st.fixed_dictionaries(
        {"builder": st.sampled_from(list(MECH_BUILDERS) + ["ball_chian", "", "run"])},
        optional={k: _toml_value() for k in keys},
    )
    run = st.fixed_dictionaries({}, optional={
        "n_steps": st.sampled_from([1, 3, 0, -2, 2.5, "x"]),
        "dt": st.sampled_from([1e-9, -1.0, 0.0, "x", 1e9]),
        "sample_every": st.sampled_from([1, 0, "x"]),
        "safety": st.sampled_from([0.5, 0.9]),
        "nonsense": st.integers(),
    })
    return st.one_of(
        st.fixed_dictionaries({"scene": scene}, optional={"run": run}),
        st.dictionaries(st.text(max_size=5), _toml_value(), max_size=3),
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_toml_doc())
def test_random_toml_documents_parse_or_raise_input_error(doc):
    """Any other exception fails the test; a document that parses gives the scene of
    the builder it names with valid run keys, and runs (a few steps) to a finite
    state or raises ``InputError`` (a bad n_steps, dt or sample_every)."""
    try:
        scene, run = scene_from_dict(doc)
    except InputError:
        return
    builder = doc["scene"]["builder"]
    assert builder in MECH_BUILDERS and scene.config.builder == builder
    assert set(doc["scene"]) - {"builder"} <= set(BUILDER_KEYS[builder])
    assert set(run) <= set(RUN_KEYS) and run == doc.get("run", {})
    if scene.n_particles > 64:
        return  # a valid but large random scene: parsing is what is tested here
    run = dict(run)
    run.setdefault("n_steps", 2)
    try:
        result = dshaft.run(scene, **run)
    except InputError:
        assert set(run) & {"n_steps", "dt", "sample_every"}
        return
    n_steps = run["n_steps"]
    assert result.summary["n_steps"] == n_steps
    assert np.all(np.isfinite(np.asarray(result.final.position)))
    assert math.isfinite(result.dt) and result.dt <= result.critical_dt
