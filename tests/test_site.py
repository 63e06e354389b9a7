"""Site batches (``dshaft batch``, ``dshaft.site``): a small site (two 1-D
sonic-echo inversions, a short forward run, a calibration, a curing check) on a
local Ray with 2 workers gives the process pool's results (where Ray is
missing, the pool runs it alone); a job whose worker
dies is retried on both executors; a failing job is recorded and stops no other;
a rerun skips finished jobs and redoes failed ones; bad site files are refused
with the entry named.

Ray is started once for the module (``ray_session``); the Ray tests are skipped
where Ray is not installed. The job kinds ``crash_once``, ``echo``, ``boom`` and
``flaky`` are this module's, run by the workers (so the Ray workers get the
repository on their path).
"""

import json
import math
import os
from pathlib import Path

import pytest

from dshaft import cli
from dshaft.errors import InputError
from dshaft.site import JobKind, Option, kinds, read_site, run_site
from dshaft.site.runner import choose_executor

# Ray and the pool start their processes by fork + exec (subprocess) from this
# process, which has used JAX: JAX warns of a fork, harmless when exec follows.
pytestmark = pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
ROOT = Path(__file__).resolve().parents[1]
SHAFT = 'length = 6.0\ndiameter = 0.5\nwave_speed = 4000.0\n'
SOIL = 'soil = [{ top = 0.0, bottom = 3.0, shear_wave_speed = 200.0 }, ' \
       '{ top = 3.0, bottom = 10.0, shear_wave_speed = 240.0 }]\n'


# --- job kinds of the tests (run in the workers) -----------------------------------

def crash_once(shaft, job, out_dir):
    """Kills its worker on the first attempt (a marker file remembers it)."""
    marker = Path(job.options["marker"])
    if not marker.exists():
        marker.write_text("crashed")
        os._exit(1)
    return {"attempted": marker.read_text(), "headline": "survived"}


def crash(shaft, job, out_dir):
    os._exit(1)


def echo(shaft, job, out_dir):
    return {"value": job.options["value"], "length": shaft.length}


def boom(shaft, job, out_dir):
    raise ValueError(f"no good\n at {shaft.name}")


def flaky(shaft, job, out_dir):
    """Fails until its marker file exists."""
    if not Path(job.options["marker"]).exists():
        raise RuntimeError("not yet")
    return {"value": 1.0}


TEST_KINDS = {
    **kinds(),
    "crash_once": JobKind("crash_once", crash_once,
                          options=(Option("marker", "str", required=True),)),
    "echo": JobKind("echo", echo, options=(Option("value", "float", 1.0),)),
    "crash": JobKind("crash", crash),
    "boom": JobKind("boom", boom),
    "flaky": JobKind("flaky", flaky, options=(Option("marker", "str", required=True),)),
}


@pytest.fixture(scope="module")
def ray_session():
    """A local Ray of 2 CPUs for the module; the workers import this module."""
    ray = pytest.importorskip("ray")
    path = os.pathsep.join([str(ROOT)] + ([os.environ["PYTHONPATH"]]
                                           if os.environ.get("PYTHONPATH") else []))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=256 * 2**20,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    yield ray
    ray.shutdown()


@pytest.fixture
def quick_executor(request) -> str:
    """"ray" (its session is up) where Ray is installed, else "pool": what does
    not depend on the executor runs on either."""
    return "ray" if _has_ray(request) else "pool"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _shaft(name: str, jobs: str, extra: str = "") -> str:
    return f'[[shafts]]\nname = "{name}"\n{SHAFT}{extra}\n{jobs}'


def _job(kind: str, **options) -> str:
    return "[[shafts.jobs]]\n" + f'kind = "{kind}"\n' + "".join(
        f"{k} = {json.dumps(v)}\n" for k, v in options.items()) + "\n"


def _by_job(doc: dict) -> dict:
    return {(j["shaft"], j["kind"], j["name"]): j for j in doc["jobs"]}


# --- the same results on Ray and in the pool -----------------------------------

@pytest.fixture(scope="module")
def small_site(tmp_path_factory):
    """Two 6 m shafts (their records from pile_1d on 5 cm segments, 2 % noise),
    each inverted; a forward run, a calibration and a curing check."""
    import dataclasses

    import dshaft
    from inverse import synthetic

    folder = tmp_path_factory.mktemp("site")
    soil = (dshaft.SoilLayer(0.0, 3.0, 180.0), dshaft.SoilLayer(3.0, 10.0, 260.0))
    truth = synthetic.Shaft("S", 6.0, 0.5, 3950.0, soil=soil, pulse_width=0.55e-3)
    for seed, shaft in enumerate((truth, dataclasses.replace(
            truth, defects=(dshaft.Defect("neck", 2.5, 0.5, 0.65),))), 1):
        times, v, force = synthetic.blows(shaft, seed=seed, resolution=0.05)
        synthetic.write_csv(folder / f"S{seed}.csv", times, v, force)
    _write(folder / "chain.toml", '[scene]\nbuilder = "ball_chain"\nn_balls = 20\n'
           'spacing = 1.0\nmass = 1.5708\nkn = 4000.0\nrestitution = 0.3\n'
           'impulse_velocity = 1.0\n[run]\nduration = 2.0\n'
           'receivers = { velocity = [0, 19] }\n')
    invert = _job("sonic_echo", max_defects=0, starts=1, iterations=10)
    text = (_shaft("S1", invert + _job("calibration", youngs=30e9, poisson=0.2,
                                        spacing=0.05, rotations=False, width=8.0),
                   SOIL + 'records = { sonic_echo = ["S1.csv"] }\n')
            + _shaft("S2", invert + _job("forward", scene="chain.toml")
                     + _job("curing", duration_h=12.0, spacing=0.1),
                     SOIL + 'records = { sonic_echo = ["S2.csv"] }\n'
                     'ground = { extent = 0.5, depth_below_toe = 0.5 }\n'))
    return read_site(_write(folder / "site.toml", text))


def _close(a, b, where=""):
    """Equal to round-off: numbers within rtol 1e-9, everything else equal."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (where, a, b)
    else:
        assert a == b, (where, a, b)


def _has_ray(request) -> bool:
    """Whether the module's Ray is up (started here where Ray is installed)."""
    try:
        request.getfixturevalue("ray_session")
    except pytest.skip.Exception:
        return False
    return True


def test_a_small_site_gives_the_same_results_on_ray_and_in_the_pool(
        request, small_site, tmp_path):
    """Where Ray is missing, the pool's half alone."""
    cache = tmp_path / "jax_cache"  # one cache: the pool's run reads Ray's programs
    runs = {executor: run_site(small_site, tmp_path / executor, executor=executor,
                               workers=2, compile_cache=cache)
            for executor in (["ray"] if _has_ray(request) else []) + ["pool"]}
    pool_jobs = _by_job(runs["pool"])
    assert len(pool_jobs) == 5
    for key, job in pool_jobs.items():
        assert job["status"] == "done", (key, job["error"])
    if "ray" in runs:
        assert runs["ray"]["executor"] == "ray"
        ray_jobs = _by_job(runs["ray"])
        assert ray_jobs.keys() == pool_jobs.keys()
        for key, job in ray_jobs.items():
            assert job["status"] == "done", (key, job["error"])
            _close(job["result"], pool_jobs[key]["result"], str(key))
    assert pool_jobs[("S1", "sonic_echo", "")]["result"]["verdict"] == "intact"
    assert pool_jobs[("S1", "calibration", "")]["result"]["converged"]
    assert pool_jobs[("S2", "curing", "")]["result"]["verdict"] == "pass"
    assert (tmp_path / "pool" / "jobs" / "S2__forward" / "run.h5").is_file()
    report = json.loads((tmp_path / "pool" / "site_report.json").read_text())
    assert report["complete"] and report["counts"]["done"] == 5
    assert set(report["jobs"][0]) >= {"shaft", "kind", "status", "seconds", "result",
                                      "error"}
    assert (tmp_path / "pool" / "plots" / "S2.png").is_file()
    assert "S2" in (tmp_path / "pool" / "site_summary.html").read_text()


# --- a worker that dies, a job that fails ----------------------------------------

def _crash_site(folder: Path):
    text = _shaft("C1", _job("crash_once", marker=str(folder / "crashed"))
                  + _job("echo", value=2.5))
    return read_site(_write(folder / "site.toml", text), TEST_KINDS)


@pytest.mark.parametrize("executor", ["pool", "ray"])
def test_a_killed_workers_job_is_retried(executor, request, tmp_path):
    if executor == "ray":
        request.getfixturevalue("ray_session")
    doc = run_site(_crash_site(tmp_path), tmp_path / "out", executor=executor,
                   workers=2, compile_cache=False)
    jobs = _by_job(doc)
    crashed = jobs[("C1", "crash_once", "")]
    assert (tmp_path / "crashed").is_file()  # the first attempt ran and died
    assert crashed["status"] == "done", crashed["error"]
    assert crashed["result"]["attempted"] == "crashed"
    assert jobs[("C1", "echo", "")]["result"]["value"] == 2.5
    if executor == "pool":
        assert crashed["attempts"] == 2


def test_a_job_that_never_recovers_fails_after_its_retries(tmp_path):
    text = _shaft("C1", _job("crash"))
    site = read_site(_write(tmp_path / "site.toml", text), TEST_KINDS)
    doc = run_site(site, tmp_path / "out", executor="pool", workers=1,
                   compile_cache=False, retries=1)
    (job,) = doc["jobs"]
    assert job["status"] == "failed" and job["attempts"] == 2
    assert job["error"].startswith("WorkerLost: ")


def test_a_rerun_skips_done_jobs_and_redoes_failed_ones(quick_executor, tmp_path):
    marker = tmp_path / "fixed"
    text = _shaft("R1", _job("echo", value=1.0) + _job("flaky", marker=str(marker)))
    site = read_site(_write(tmp_path / "site.toml", text), TEST_KINDS)
    out = tmp_path / "out"
    first = _by_job(run_site(site, out, executor=quick_executor, workers=2,
                             compile_cache=False))
    assert first[("R1", "flaky", "")]["status"] == "failed"
    assert first[("R1", "flaky", "")]["error"] == "RuntimeError: not yet"
    assert json.loads((out / "jobs" / "R1__echo.json").read_text())["status"] == "done"

    marker.write_text("")
    second = _by_job(run_site(site, out, executor=quick_executor, workers=2,
                              compile_cache=False))
    assert second[("R1", "echo", "")]["status"] == "skipped"
    assert second[("R1", "echo", "")]["result"] == first[("R1", "echo", "")]["result"]
    assert second[("R1", "flaky", "")]["status"] == "done"

    changed = read_site(_write(tmp_path / "site.toml", text.replace(
        "value = 1.0", "value = 7.0")), TEST_KINDS)
    third = _by_job(run_site(changed, out, executor=quick_executor, workers=2,
                             compile_cache=False))
    assert third[("R1", "echo", "")]["status"] == "done"  # its input changed
    assert third[("R1", "echo", "")]["result"]["value"] == 7.0
    assert third[("R1", "flaky", "")]["status"] == "skipped"


def test_a_failing_job_stops_no_other_and_its_error_is_one_line(tmp_path):
    text = _shaft("E1", _job("boom") + _job("echo", value=3.0))
    site = read_site(_write(tmp_path / "site.toml", text), TEST_KINDS)
    run_site(site, tmp_path / "out", executor="pool", workers=2, compile_cache=False)
    jobs = _by_job(json.loads((tmp_path / "out" / "site_report.json").read_text()))
    assert jobs[("E1", "boom", "")]["status"] == "failed"
    assert jobs[("E1", "boom", "")]["error"] == "ValueError: no good at E1"
    assert jobs[("E1", "echo", "")]["status"] == "done"
    assert jobs[("E1", "echo", "")]["result"] == {"value": 3.0, "length": 6.0}


def test_cli_runs_a_site_and_exits_1_naming_the_failures(quick_executor, tmp_path,
                                                         capsys):
    scene = ('[scene]\nbuilder = "ball_chain"\nn_balls = 5\nspacing = 1.0\n'
             'mass = 1.0\nkn = 100.0\nrestitution = 0.5\nimpulse_velocity = 1.0\n'
             '[run]\nduration = {}\n')
    _write(tmp_path / "good.toml", scene.format("0.5"))
    _write(tmp_path / "bad.toml", scene.format("-1.0"))
    text = _shaft("F1", _job("forward", scene="good.toml", save=False)
                  + _job("forward", name="bad", scene="bad.toml"))
    site = _write(tmp_path / "site.toml", text)
    status = cli.main(["batch", str(site), "-o", str(tmp_path / "out"),
                       "--executor", quick_executor, "--workers", "2"])
    assert status == 1
    assert "1 of 2 jobs failed" in capsys.readouterr().err
    jobs = _by_job(json.loads((tmp_path / "out" / "site_report.json").read_text()))
    assert jobs[("F1", "forward", "")]["status"] == "done"
    bad = jobs[("F1", "forward", "bad")]
    assert bad["status"] == "failed" and "duration" in bad["error"]
    assert "\n" not in bad["error"]


# --- bad site files -----------------------------------------------------------

BAD_SITES = [
    (_shaft("B1", _job("fourier")),
     r"shafts\[0\]\.jobs\[0\]\.kind='fourier' is not one of .*'sonic_echo'"),
    (_shaft("B1", _job("echo"), 'records = { sonic_echo = ["missing.csv"] }\n'),
     r"shafts\[0\]\.records\.sonic_echo\[0\]='missing.csv' does not exist"),
    (_shaft("B1", _job("echo")).replace("diameter = 0.5\n", ""),
     r"shafts\[0\]\.diameter is missing"),
    (_shaft("B1", _job("echo")) + _shaft("B2", _job("echo", value="big")),
     r"shafts\[1\]\.jobs\[0\]\.value='big' must be a number"),
    (_shaft("B1", _job("echo")).replace("length = 6.0", 'length = "6 m"'),
     r"shafts\[0\]\.length='6 m' must be a number > 0 \(m\)"),
    (_shaft("B1", _job("sonic_echo")),
     r"shafts\[0\]\.jobs\[0\]: a 'sonic_echo' job needs the shaft's records\.sonic_echo"),
    (_shaft("B1", _job("echo", valeu=1.0)),
     r"unknown key 'valeu' in shafts\[0\]\.jobs\[0\] \(echo\); did you mean 'value'"),
    (_shaft("B1", _job("echo")) + _shaft("B1", _job("echo")),
     r"shafts\[1\]: shaft name 'B1' is also shafts\[0\]'s"),
    (_shaft("B1", _job("crash_once")), r"shafts\[0\]\.jobs\[0\]\.marker is missing"),
    (_shaft("B1", _job("calibration", youngs=30e9, poisson=0.7, spacing=0.05)),
     r"shafts\[0\]\.jobs\[0\] \(calibration\): poisson=0\.7"),
    (_shaft("B1", _job("echo"), 'ground = { conductivity = -1.0 }\n'),
     r"shafts\[0\]\.ground: Soil\.conductivity"),
]


@pytest.mark.parametrize("text, match", BAD_SITES)
def test_bad_site_files_name_the_entry(text, match, tmp_path):
    path = _write(tmp_path / "site.toml", text)
    with pytest.raises(InputError, match=f"site.toml: {match}"):
        read_site(path, TEST_KINDS)


def test_cli_refuses_a_bad_site_in_one_line(tmp_path, capsys):
    path = _write(tmp_path / "site.toml", _shaft("B1", _job("fourier")))
    assert cli.main(["batch", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dshaft: error: ") and err.count("\n") == 1
    assert "shafts[0].jobs[0].kind='fourier'" in err
    assert not (tmp_path / "out").exists()
    assert cli.main(["batch", str(tmp_path / "nowhere.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_ray_asked_for_without_ray_says_how_to_install(monkeypatch):
    from dshaft.site import runner

    monkeypatch.setattr(runner, "ray_available", lambda: False)
    with pytest.raises(InputError, match=r'pip install "\.\[cluster\]"'):
        choose_executor("auto", address="10.0.0.1:6379")
    with pytest.raises(InputError, match="needs Ray"):
        choose_executor("ray")
    assert choose_executor("auto") == "pool"
    with pytest.raises(InputError, match="goes with --executor ray"):
        choose_executor("pool", address="10.0.0.1:6379")


def test_example_site_file_reads():
    site = read_site(ROOT / "examples" / "site" / "site.toml")
    assert {job.kind for _, job in site.jobs()} == {
        "sonic_echo", "tip", "forward", "curing", "calibration"}
