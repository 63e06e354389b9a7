"""CLI, TOML scenes and HDF5 results: round trips and one-line errors."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

import dshaft
from dshaft import cli
from dshaft.errors import InputError
from dshaft.io import scene_from_dict


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dshaft.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_result_save_and_load_round_trip(tmp_path):
    scene = dshaft.scenes.ball_chain(n_balls=20)
    r = dshaft.run(scene, n_steps=30, receivers={"velocity": [0, 19], "force": [5]})
    path = tmp_path / "chain.h5"
    r.save(path)
    back = dshaft.load(path)
    assert np.allclose(back.times, r.times)
    assert np.allclose(back.receivers["velocity"], r.receivers["velocity"])
    assert back.receiver_nodes["velocity"] == [0, 19]
    assert np.allclose(back.energy["total"], r.energy["total"])
    assert np.allclose(back.final.position, r.final.position)
    assert back.builder == "ball_chain" and back.builder_args["n_balls"] == "20"
    assert back.params["kn"] == pytest.approx(4000.0)
    with h5py.File(path) as f:
        assert f["receivers/velocity"].attrs["unit"] == "m/s"
        assert f["params/kn"].attrs["unit"] == "N/m"
        assert f.attrs["dt"] == pytest.approx(r.dt)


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


def test_toml_scene_runs_from_the_cli(tmp_path):
    (tmp_path / "stack.toml").write_text(
        '[scene]\nbuilder = "ball_stack"\nn_balls = 9\nkn = 4000.0\n'
        '[run]\nduration = 1.0\nreceivers = { velocity = [8] }\n'
    )
    out = tmp_path / "out.h5"
    assert cli.main(["run", str(tmp_path / "stack.toml"), "-o", str(out)]) == 0
    back = dshaft.load(out)
    assert back.receivers["velocity"].shape[1:] == (1, 3)
    assert back.times[-1] == pytest.approx(1.0, abs=back.dt)


@pytest.mark.parametrize("doc,match", [
    ({"scene": {"builder": "ball_stack", "n_bals": 9}}, "did you mean 'n_balls'"),
    ({"scene": {"builder": "ball_stak"}}, "did you mean 'ball_stack'"),
    ({"scene": {"builder": "ball_stack"}, "run": {"duraton": 1.0}}, "did you mean 'duration'"),
    ({"scene": {"builder": "ball_stack"}, "runn": {}}, "did you mean 'run'"),
    ({"scene": {"n_balls": 3}}, "builder"),
    ({"scene": {"builder": "ball_stack", "kn": -1.0}}, "kn"),
])
def test_toml_errors_name_the_key(doc, match):
    with pytest.raises(InputError, match=match):
        scene_from_dict(doc)


@pytest.mark.parametrize("content", [
    '[scene]\nbuilder = "ball_stack"\nn_bals = 9\n',
    '[scene\nbuilder = "x"\n',
    '[scene]\nbuilder = "ball_chain"\n[run]\nduration = 1.0\ndt = 1.0\n',
])
def test_cli_errors_are_one_line_with_status_2(tmp_path, content):
    (tmp_path / "bad.toml").write_text(content)
    proc = _cli("run", str(tmp_path / "bad.toml"), "-o", str(tmp_path / "o.h5"))
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("dshaft: error:")
    assert "Traceback" not in proc.stderr


def test_cli_unknown_command_and_missing_file():
    for args in (["frobnicate"], ["run", "missing.toml", "-o", "x.h5"]):
        proc = _cli(*args)
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_validate_json_fields():
    proc = _cli("validate", "--json", "--fast", "--only", "stack_energy", "--only", "love")
    assert proc.returncode == 0, proc.stderr
    cases = json.loads(proc.stdout)
    assert {c["name"] for c in cases} == {
        "stack_energy_initial", "stack_energy_drift", "love_weber_c11"}
    for c in cases:
        assert set(c) == {"name", "value", "reference", "unit", "rel_error", "tolerance",
                          "passed"}
        assert c["passed"]
