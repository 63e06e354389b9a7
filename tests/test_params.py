"""The parameter schema: one declaration per law or term, read by every consumer."""

import numpy as np
import pytest

import dshaft
from dshaft import params
from dshaft.errors import InputError
from dshaft.contacts import LAWS, bonds
from dshaft.mechanics import terms
from dshaft.params import Param


def test_every_mechanics_law_declares_its_parameters():
    table = params.schema("mechanics")
    for p in bonds.PARAMS + tuple(p for law in LAWS.values() for p in law.params):
        assert table[p.name].unit == p.unit
    assert table["kn"].per_bond and table["mass"].per_particle
    assert not table["gravity"].per_bond
    assert table["damping"].enables == "dashpots"
    assert params.unit("youngs") == "Pa" and params.unit("kn") == "N/m"
    assert params.unit("no_such_parameter") == ""


def test_defaults_fill_from_the_schema_and_refuse_unknown_names():
    out = params.defaults("mechanics", kn=5.0)
    assert float(out["kn"]) == 5.0 and float(out["ks"]) == 0.0
    with pytest.raises(KeyError, match="knn"):
        params.defaults("mechanics", knn=1.0)


def test_a_new_term_is_one_registration_and_units_must_agree():
    try:
        params.register("test-kind", "spring", (Param("k", "N/m", 1.0, "stiffness"),))
        params.register("test-kind", "damper", (Param("c", "N s/m", 0.0, "damping"),))
        assert list(params.defaults("test-kind")) == ["k", "c"]
        with pytest.raises(ValueError, match="unit"):
            params.register("test-kind", "other", (Param("k", "Pa", 0.0, "modulus"),))
    finally:
        params._TERMS.pop("test-kind", None)


def test_shape_rules_come_from_the_schema():
    assert terms.shape_allowed("kn", (7,), 4, 7)
    assert not terms.shape_allowed("kn", (4,), 4, 7)
    assert terms.shape_allowed("mass", (4,), 4, 7)
    assert not terms.shape_allowed("gravity", (4,), 4, 7)


def test_a_run_refuses_a_parameter_shape_the_schema_does_not_allow():
    scene = dshaft.scenes.ball_chain(n_balls=5)
    with pytest.raises(InputError, match=r"params\['gravity'\] has shape \(5,\)"):
        dshaft.run(scene.with_params(gravity=np.ones(5)), n_steps=2)
    with pytest.raises(InputError, match=r"\(4,\) per bond"):
        dshaft.run(scene.with_params(kn=np.ones(3)), n_steps=2)
    ok = dshaft.run(scene.with_params(kn=np.full(4, 4000.0)), n_steps=2)
    assert ok.summary["backend"] == "generic/flat"
