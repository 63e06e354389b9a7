"""``dshaft bench`` plumbing on tiny cases: what the rows say they measured, how
sections are found and selected, how missing peers and failures are reported.
The figures themselves come from the benchmark run, never from a timed test."""

import json
import pathlib
import sys

import jax.numpy as jnp
import pytest

from dshaft import cli
from dshaft.bench import cli as bench_cli
from dshaft.bench import comparison, peers, registry, throughput, timing, workloads
from dshaft.mechanics.simulator import make_simulator


def test_forward_stencil_and_generic_paths_agree(precision):
    scene = workloads.workload_block((2, 2, 3))
    dtype = jnp.dtype(precision).type
    fast = workloads.forward(scene, dtype, 20)
    slow = workloads.forward(scene, dtype, 20, kernel="generic")
    assert (fast.backend.describe(), slow.backend.describe()) == (
        "stencil/packed", "generic/flat")
    a, b = fast.compiled(*fast.args)[0], slow.compiled(*slow.args)[0]
    tol = 1e-15 if precision == "float64" else 1e-8
    assert a.displacement.dtype == dtype
    assert float(jnp.abs(a.displacement - b.displacement).max()) < tol
    assert float(jnp.abs(a.velocity - b.velocity).max()) < 1e3 * tol
    # 20 steps of dt moved the block: the comparison is not of two initial states.
    assert float(jnp.abs(a.displacement).max()) > 1e3 * tol
    assert float(a.time) == pytest.approx(20 * workloads.DT)


@pytest.mark.parametrize("kernel", ["auto", "generic"])
def test_throughput_row_names_the_simulators_path_and_its_rate(kernel):
    row = throughput.throughput_case(32, "float64", kernel, steps=5, repeats=1)
    scene = workloads.workload_block(workloads.cells_for(32))
    expected = make_simulator(scene.config, scene.params, kernel).backend.describe()
    assert row["path"] == expected
    assert row["code"] == "rollout"
    assert (row["particles"], row["bonds"]) == (scene.config.n_particles,
                                                scene.config.n_bonds)
    assert row["particle_steps_per_s"] == pytest.approx(
        row["particles"] * row["steps"] / row["seconds"], rel=1e-12)
    assert row["bond_updates_per_s"] == pytest.approx(
        row["bonds"] * row["steps"] / row["seconds"], rel=1e-12)
    # XLA's buffers hold at least the initial state (or the backend reports none).
    state_mb = 3 * 8 * 2 * row["particles"] / 2**20  # displacement and velocity
    assert row["memory_mb"] is None or row["memory_mb"] >= state_mb


@pytest.mark.parametrize("every", [None, 1])
def test_dshaft_run_row_times_the_public_call(every):
    row = throughput.run_case(32, "float32", 4, repeats=1, sample_every=every)
    assert row["code"] == ("dshaft.run defaults" if every is None
                           else "dshaft.run sample_every=1")
    assert row["path"] == "stencil/packed" and row["dtype"] == "float32"
    assert row["steps"] == 4 and row["samples"] == 5  # every step, plus the start
    assert row["particle_steps_per_s"] == pytest.approx(32 * 4 / row["seconds"])


def test_throughput_section_puts_run_rows_beside_the_rollout_only_where_asked(
        monkeypatch):
    calls = []
    monkeypatch.setattr(throughput, "throughput_case",
                        lambda n, d, k, s, r: calls.append(("rollout", n, d, k)) or {})
    monkeypatch.setattr(throughput, "run_case",
                        lambda n, d, s, r, e: calls.append(("run", n, d, e)) or {})
    throughput.section(False, [4000, 32000])
    runs = [c for c in calls if c[0] == "run"]
    assert {c[1] for c in runs} == {32000}
    assert sorted((c[2], c[3] or 0) for c in runs) == [
        ("float32", 0), ("float32", 1), ("float64", 0), ("float64", 1)]
    calls.clear()
    throughput.section(True)
    assert {c[1] for c in calls} == {4000} and len(calls) == 8


def test_best_of_warms_up_then_keeps_the_last_output():
    seen = []
    out = timing.best_of(lambda x: seen.append(x) or len(seen), (7,), repeats=3)
    assert seen == [7, 7, 7, 7] and out.output == 4 and out.seconds >= 0
    seen.clear()
    timing.best_of(lambda: seen.append(1), warmup=False)
    assert seen == [1]
    with pytest.raises(ValueError):
        timing.best_of(lambda: None, repeats=0)


def test_missing_peers_are_reported_as_skipped(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)  # import now raises ImportError
    monkeypatch.setitem(sys.modules, "jax_md", None)
    scene = workloads.workload_block((1, 1, 1))
    assert peers.lammps_peer(scene, 2, workloads.DT).startswith("skipped")
    rows = comparison.peer_rows("tiny", scene, workloads.DT, 3, 1, best=1.0)
    notes = {r["code"]: r.get("note", "") for r in rows}
    assert notes["LAMMPS float64 1 rank"].startswith("skipped")
    assert notes["jax-md nve float32"].startswith("skipped")
    numpy_row = next(r for r in rows if r["code"] == "NumPy float64")
    assert "note" not in numpy_row and numpy_row["particle_steps_per_s"] > 0


class _EntryPoint:
    def __init__(self, name, load):
        self.name, self.value, self._load = name, f"fake:{name}", load

    def load(self):
        return self._load()


def _fake_entry_points(monkeypatch, *eps):
    def entry_points(group=None, **kw):
        return list(eps) if group == registry.GROUP else []

    monkeypatch.setattr("importlib.metadata.entry_points", entry_points)


def _broken():
    raise ImportError("no module named fake")


def test_an_entry_points_sections_are_found_and_run(monkeypatch, capsys):
    plugin = [registry.Section("1.fake", "fake rates", lambda quick: [{"q": quick}]),
              registry.Section("fake", "fake section", lambda quick: {"rows": []})]
    _fake_entry_points(monkeypatch, _EntryPoint("fake", lambda: plugin))
    keys = [s.key for s in registry.sections()]
    assert keys[-2:] == ["1.fake", "fake"]
    assert "calibration" not in keys  # found through the entry point only
    assert cli.main(["bench", "--quick", "--json", "--sections", "1.fake,fake"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["1"]["fake"] == {"results": [{"q": True}]}
    assert out["fake"]["rows"] == [] and "2" not in out


def test_a_broken_entry_point_is_a_failed_section(monkeypatch, capsys):
    _fake_entry_points(monkeypatch, _EntryPoint("broken", _broken))
    assert cli.main(["bench", "--json", "--sections", "broken"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert "no module named fake" in out["broken"]["failed"]


def test_a_section_brings_its_sub_tables():
    found = [registry.Section(k, k, None) for k in ("1", "1.a", "2", "2.b", "3")]
    steps = bench_cli.plan(found, "1,2.b")
    assert [(k, t and t.key, [s.key for s in subs]) for k, t, subs in steps] == [
        ("1", "1", ["1.a"]), ("2", None, ["2.b"])]
    assert [k for k, _, _ in bench_cli.plan(found, None)] == ["1", "2", "3"]


def test_bad_bench_arguments_give_one_line_and_status_2(capsys):
    assert cli.main(["bench", "--sections", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sections" in err[0] and "'9'" in err[0]
    assert cli.main(["bench", "--sizes", "abc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sizes" in err[0]


def test_only_the_bench_entry_sets_the_precision_flag():
    src = pathlib.Path(bench_cli.__file__).parent
    readers = sorted(p.name for p in src.glob("*.py")
                     if "jax_enable_x64" in p.read_text()
                     or "working_dtype" in p.read_text())
    assert readers == ["cli.py"]


def test_memory_is_none_where_the_backend_does_not_report_it():
    class NoAnalysis:
        def memory_analysis(self):
            raise NotImplementedError

    assert timing.memory_mb(NoAnalysis()) is None
