"""HDF5 result files (``dshaft.io``): round trip, units from the parameter schema,
one-line errors for missing and foreign files."""

import h5py
import numpy as np
import pytest

import dshaft
from dshaft import params as schema
from dshaft.errors import InputError


def test_result_save_and_load_round_trip(tmp_path):
    scene = dshaft.scenes.ball_chain(n_balls=20)
    r = dshaft.run(scene, n_steps=30, receivers={"velocity": [0, 19], "force": [5]})
    path = tmp_path / "chain.h5"
    r.save(path)
    back = dshaft.load(path)
    assert len(back.times) == 31
    assert np.allclose(back.times, r.times)
    assert np.allclose(back.receivers["velocity"], r.receivers["velocity"])
    assert np.allclose(back.receivers["force"], r.receivers["force"])
    assert back.receiver_nodes == {"velocity": [0, 19], "force": [5]}
    assert set(back.energy) == set(r.energy)
    assert np.allclose(back.energy["total"], r.energy["total"])
    assert np.allclose(back.final.position, r.final.position)
    assert np.allclose(back.final.velocity, r.final.velocity)
    assert back.builder == "ball_chain" and back.builder_args["n_balls"] == "20"
    assert back.params["kn"] == pytest.approx(4000.0)
    assert back.dt == pytest.approx(r.dt)
    assert back.critical_dt == pytest.approx(r.critical_dt)
    assert back.summary == r.summary and back.version == dshaft.__version__
    assert not back.interrupted
    with h5py.File(path) as f:
        assert f["receivers/velocity"].attrs["unit"] == "m/s"
        assert f["receivers/force"].attrs["unit"] == "N"
        assert list(f["receivers/velocity"].attrs["nodes"]) == [0, 19]
        assert f["energy/total"].attrs["unit"] == "J"
        assert f["times"].attrs["unit"] == "s"


@pytest.fixture(scope="module")
def block_file(tmp_path_factory):
    """A two-step run of a loaded block with every mechanics parameter in play."""
    scene = dshaft.scenes.fcc_block(cells=(1, 1, 1), ks=1e5, friction=0.5, eps_max=1e-3)
    scene = dshaft.scenes.with_load(scene, "half_sine", "top", amplitude=10.0,
                                    duration=1e-4)
    path = tmp_path_factory.mktemp("io") / "block.h5"
    dshaft.run(scene, n_steps=2, output=path)
    return path


def _param_units(path) -> dict:
    with h5py.File(path) as f:
        return {name: f["params"][name].attrs["unit"] for name in f["params"]}


def test_params_are_written_with_their_schema_units(block_file):
    units = _param_units(block_file)
    declared = schema.schema("mechanics")
    assert {n for n in units if not n.startswith("loads[")} == set(declared)
    for name, param in declared.items():
        assert units[name] == param.unit, name
    assert units["kn"] == "N/m" and units["mass"] == "kg" and units["youngs"] == "Pa"
    assert units["gravity"] == "m/s^2" and units["eps_max"] == "m"
    assert units["damping"] == "1"


def test_load_params_are_written_with_units(block_file):
    units = _param_units(block_file)
    assert units["loads[0].amplitude"] == "N" and units["loads[0].duration"] == "s"


def test_load_rejects_missing_and_foreign_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        dshaft.load(tmp_path / "nope.h5")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(InputError, match="not a readable HDF5"):
        dshaft.load(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(InputError, match="not a dshaft result"):
        dshaft.load(tmp_path / "other.h5")
