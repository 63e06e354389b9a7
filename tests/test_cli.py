"""The command line (``dshaft.cli``): ``run`` of a TOML scene, one-line errors with
status 2, ``validate --json``."""

import json
import subprocess
import sys

import pytest

import dshaft
from dshaft import cli


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dshaft.cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=600)


def test_toml_scene_runs_from_the_cli(tmp_path, capsys):
    (tmp_path / "stack.toml").write_text(
        '[scene]\nbuilder = "ball_stack"\nn_balls = 9\nkn = 4000.0\n'
        '[run]\nduration = 1.0\nreceivers = { velocity = [8] }\n'
    )
    out = tmp_path / "out.h5"
    assert cli.main(["run", str(tmp_path / "stack.toml"), "-o", str(out)]) == 0
    back = dshaft.load(out)
    assert back.builder == "ball_stack" and back.builder_args["n_balls"] == "9"
    assert back.receivers["velocity"].shape[1:] == (1, 3)
    assert back.receiver_nodes["velocity"] == [8]
    assert back.times[-1] == pytest.approx(1.0, abs=back.dt)
    assert f"wrote {out}: {len(back.times)} samples" in capsys.readouterr().out


@pytest.mark.parametrize("content", [
    '[scene]\nbuilder = "ball_stack"\nn_bals = 9\n',
    '[scene\nbuilder = "x"\n',
    '[scene]\nbuilder = "ball_chain"\n[run]\nduration = 1.0\ndt = 1.0\n',
    None,  # no such file
], ids=["unknown_key", "bad_toml", "dt_too_large", "missing_file"])
def test_run_errors_are_one_line_with_status_2(tmp_path, capsys, content):
    scene = tmp_path / "bad.toml"
    if content is not None:
        scene.write_text(content)
    assert cli.main(["run", str(scene), "-o", str(tmp_path / "o.h5")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dshaft: error:")
    assert not (tmp_path / "o.h5").exists()


def test_unknown_command_is_one_line_with_status_2(capsys):
    assert cli.main(["frobnicate"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dshaft: error:")


def test_entry_point_exits_2_with_one_line_and_no_traceback(tmp_path):
    proc = _cli("run", "missing.toml", "-o", "x.h5", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("dshaft: error:")
    assert "Traceback" not in proc.stderr


def test_validate_json_fields(capsys):
    args = ["validate", "--json", "--fast", "--only", "stack_energy", "--only", "love"]
    assert cli.main(args) == 0
    cases = json.loads(capsys.readouterr().out)
    assert {c["name"] for c in cases} == {
        "stack_energy_initial", "stack_energy_drift", "love_weber_c11"}
    for c in cases:
        assert set(c) == {"name", "value", "reference", "unit", "rel_error",
                          "tolerance", "passed"}
        assert c["passed"]
        assert abs(c["rel_error"]) <= c["tolerance"]
