"""``dshaft bench`` plumbing on tiny cases (the figures themselves come from the
benchmark run, never from a timed test)."""

import sys

import jax.numpy as jnp
import pytest

from dshaft import bench, cli


@pytest.mark.parametrize("generic", [False, True])
def test_throughput_case_reports_its_path_and_rates(generic):
    row = bench.throughput_case(500, "float64", generic, steps=5, repeats=1)
    assert row["path"] == ("generic" if generic else "stencil")
    assert row["particles"] == 500 and row["bonds"] > 0
    assert row["particle_steps_per_s"] > 0 and row["bond_updates_per_s"] > 0


def test_forward_fn_paths_agree():
    scene = bench.workload_block((2, 2, 3))
    params, state = bench._prepared(scene, jnp.float64)
    dt = jnp.asarray(bench.DT)
    fast = bench.forward_fn(scene.config, 20)(params, state, dt)(params, state, dt)[0]
    slow = bench.forward_fn(scene.config, 20, generic=True)(params, state, dt)(
        params, state, dt)[0]
    assert float(jnp.abs(fast.displacement - slow.displacement).max()) < 1e-15


def test_a_missing_peer_is_skipped_not_failed(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)  # import now raises ImportError
    scene = bench.workload_block((1, 1, 1))
    out = bench.lammps_peer(scene, 2, bench.DT)
    assert isinstance(out, str) and out.startswith("skipped")
    assert "skipped" in bench._optional("no_such_module_xyz", "f", True, "thing")


def test_bad_bench_arguments_give_one_line_and_status_2(capsys):
    assert cli.main(["bench", "--sections", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sections" in err[0]
    assert cli.main(["bench", "--sizes", "abc"]) == 2
    assert "--sizes" in capsys.readouterr().err
