"""Setup that scales with the scene: the critical time step on the device against
the host iteration and dense eigenvalues, its rigorous bound, the memory
estimate's refusals (API and CLI), and the compiles a new scene size costs.
Small scenes only; the speed figures are in ``dshaft bench`` (section "setup")."""

import numpy as np
import pytest

import dshaft
from dshaft import cli, memory, scenes
from dshaft.bench import setup as bench_setup
from dshaft.errors import InputError, MemoryLimitError
from dshaft.mechanics import timestep
from dshaft.mechanics.config import MechConfig
from dshaft.mechanics.terms import scene_params


@pytest.fixture
def device_path(monkeypatch):
    """Every estimate on the device (jitted), however small the scene."""
    monkeypatch.setattr(timestep, "DEVICE_PAIRS", 0)
    timestep._cached_step.cache_clear()
    yield
    timestep._cached_step.cache_clear()


def _dense_lambda_max(config, kn, ks, mass):
    """Largest eigenvalue of M^-1 K over translations (no rotations), dense."""
    n = config.n_particles
    k = np.zeros((3 * n, 3 * n))
    kn = np.broadcast_to(kn, (config.n_bonds,))
    for b, (i, j, v) in enumerate(zip(config.bond_i, config.bond_j, config.bond_vector)):
        e = v / np.linalg.norm(v)
        block = kn[b] * np.outer(e, e) + ks * (np.eye(3) - np.outer(e, e))
        for a, c, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            k[3 * a:3 * a + 3, 3 * c:3 * c + 3] += s * block
    free = np.repeat(~np.asarray(config.fixed), 3)
    return np.linalg.eigvalsh(k[np.ix_(free, free)] / mass).max()


def test_device_estimate_meets_the_chain_and_dense_checks(device_path):
    # The checks of test_timestep.py, on the jitted path.
    chain = scenes.ball_chain(n_balls=200, kn=4000.0, mass=1.5708, restitution=1.0)
    h = timestep.critical_time_step(chain.config, chain.params)
    exact_omega = 2 * np.sqrt(4000.0 / 1.5708) * np.cos(np.pi / (2 * 199 + 1))
    assert h == pytest.approx(2 / exact_omega / 1.02, rel=2e-3)
    block = scenes.fcc_block(cells=(2, 2, 2), spacing=0.1, kn=1e6, ks=3e5, fixed="none",
                             rotations=False)
    omega = np.sqrt(_dense_lambda_max(block.config, 1e6, 3e5, float(block.params["mass"])))
    assert timestep.omega_max(block.config, block.params) == pytest.approx(1.02 * omega,
                                                                           rel=1e-3)
    lin = scenes.binary_collision(contact="linear", kn=1e5, radius=0.01)
    m = float(lin.params["mass"])
    assert timestep.omega_max(lin.config, lin.params, lin.state.velocity) == pytest.approx(
        1.02 * np.sqrt(2e5 / m), rel=1e-6)


def _cases():
    yield "chain", scenes.ball_chain(30)
    yield "block", scenes.fcc_block(cells=(3, 3, 3), kn=1e7, restitution=0.8)
    yield "rotations", scenes.fcc_block(cells=(3, 3, 3), kn=1e7, ks=3e6)
    yield "111_gravity", scenes.fcc_block(cells=(2, 2, 3), orientation="111", kn=1e7,
                                          gravity=9.81)
    yield "hertz", scenes.binary_collision()
    block = scenes.fcc_block(cells=(3, 3, 3), kn=1e7)
    z = block.config.reference[:, 2]
    stiff = (z[block.config.bond_i] < z.mean()) & (z[block.config.bond_j] < z.mean())
    yield "contrast", block.with_params(kn=np.where(stiff, 1e10, 1e7))


@pytest.mark.parametrize("scene", [pytest.param(s, id=n) for n, s in _cases()])
def test_device_and_host_iterations_agree(scene, monkeypatch):
    cfg, params, vel = scene.config, scene.params, scene.state.velocity
    host, device = {}, {}
    w_host = timestep.omega_max(cfg, params, vel, info=host)
    monkeypatch.setattr(timestep, "DEVICE_PAIRS", 0)
    monkeypatch.setattr(timestep, "_PART", 64)  # (the pairs in parts, as at scale)
    w_device = timestep.omega_max(cfg, params, vel, info=device)
    assert not host["device"] and device["device"]
    assert w_device == pytest.approx(w_host, rel=1e-9)
    assert device["products"] == host["products"]
    assert device["bound"] == pytest.approx(host["bound"], rel=1e-9)  # (padding adds 0)


def test_bound_is_above_the_spectrum_and_exact_on_a_periodic_block():
    rng = np.random.default_rng(1)
    # Heterogeneous stiffness, shear springs, a fixed bottom: the bound holds.
    block = scenes.fcc_block(cells=(2, 2, 2), spacing=0.1, kn=1e6, ks=2e5,
                             rotations=False)
    kn = rng.uniform(1e5, 3e6, block.config.n_bonds)
    params = dict(block.params, kn=kn)
    info = {}
    timestep.omega_max(block.config, params, info=info)
    dense = _dense_lambda_max(block.config, kn, 2e5, float(block.params["mass"]))
    assert info["bound"] >= dense * (1 - 1e-12)
    assert info["lambda"] == pytest.approx(dense, rel=1e-6)
    # A periodic block is the bulk: its top (the X point, 8 k/m) is the bound, and the
    # iteration stops there after a few dozen products at most.
    periodic = scenes.fcc_block(cells=(3, 3, 3), kn=1e6, fixed="none",
                                periodic=(True, True, True))
    info = {}
    timestep.omega_max(periodic.config, periodic.params, info=info)
    m = float(periodic.params["mass"])
    assert info["bound"] == pytest.approx(8e6 / m, rel=1e-12)
    assert _dense_lambda_max(periodic.config, 1e6, 0.0, m) == pytest.approx(8e6 / m,
                                                                            rel=1e-9)
    assert info["by_bound"] and info["products"] < 40


def test_bound_with_rotations_and_ground_springs_stays_above_lanczos():
    block = scenes.fcc_block(cells=(3, 3, 2), kn=1e7, ks=3e6)
    info = {}
    timestep.omega_max(block.config, block.params, info=info)
    assert not info["by_bound"] and info["bound"] >= info["lambda"]
    config = MechConfig(builder="test", builder_args=(), reference=np.zeros((1, 3)),
                        radius=np.full(1, 0.01), fixed=np.zeros(1, bool),
                        bond_i=np.zeros(0, np.int64), bond_j=np.zeros(0, np.int64),
                        bond_vector=np.zeros((0, 3)), dashpots=False, ground=True)
    params = scene_params(mass=0.7, ground_stiffness=np.array([[3e4, 1.2e5, 1.5e4]]))
    info = {}
    timestep.omega_max(config, params, info=info)
    assert info["bound"] == pytest.approx(1.2e5 / 0.7, rel=1e-12) and info["by_bound"]


def test_a_uniform_block_ends_on_the_bound_close_to_full_lanczos(monkeypatch):
    periodic = scenes.fcc_block(cells=(6, 6, 6), kn=1e7, periodic=(True, True, False))
    info = {}
    h = timestep.critical_time_step(periodic.config, periodic.params)
    timestep.omega_max(periodic.config, periodic.params, info=info)
    assert info["by_bound"]
    tol = timestep.BOUND_TOL
    monkeypatch.setattr(timestep, "BOUND_TOL", -1.0)  # never: Lanczos to the end
    timestep._cached_step.cache_clear()
    full = timestep.critical_time_step(periodic.config, periodic.params)
    timestep._cached_step.cache_clear()
    # The bound is the safe side, within sqrt(1 - BOUND_TOL) of the iteration's step.
    assert full * np.sqrt(1 - tol) <= h <= full


def test_array_sizes_are_padded_to_few_buckets():
    sizes = [timestep._bucket(n) for n in range(1, 5000)]
    assert all(b >= n for n, b in zip(range(1, 5000), sizes))
    assert all(b <= max(64, n * 1.125) for n, b in zip(range(1, 5000), sizes))
    assert len(set(sizes)) < 60


def test_a_second_size_on_the_device_path_reuses_the_compiled_estimate(device_path):
    a = scenes.fcc_block(cells=(3, 6, 7), fixed="none")  # 504 nodes, 2408 bonds
    b = scenes.fcc_block(cells=(5, 5, 5), fixed="none")  # 500 nodes, 2430 bonds
    assert timestep.padded_sizes(a.config.n_particles, a.config.n_bonds) == \
        timestep.padded_sizes(b.config.n_particles, b.config.n_bonds)
    timestep.omega_max(a.config, a.params)
    with bench_setup.counting_compiles() as compiles:
        timestep.omega_max(b.config, b.params)
    assert compiles.count == 0


def test_a_new_scene_size_costs_few_compiles():
    dshaft.run(scenes.fcc_block(cells=(3, 3, 3)), n_steps=10)
    with bench_setup.counting_compiles() as compiles:
        dshaft.run(scenes.fcc_block(cells=(3, 3, 4)), n_steps=10)
    # the state's initialisation, the first record (with the final state's
    # energy and positions) and the loop; before: 6
    assert compiles.count <= 3


def test_a_block_too_large_for_memory_is_refused_before_allocation():
    with pytest.raises(MemoryLimitError) as err:
        scenes.fcc_block(cells=(2000, 2000, 2000))
    message = str(err.value)
    assert "2000x2000x2000 cells" in message and "GiB available" in message
    assert "coarser spacing or a smaller block" in message
    assert isinstance(err.value, InputError)
    with pytest.raises(MemoryLimitError, match="chain of"):
        scenes.ball_chain(n_balls=10**11)


def test_the_cli_refuses_it_in_one_line_with_status_2(tmp_path, capsys):
    path = tmp_path / "huge.toml"
    path.write_text('[scene]\nbuilder = "fcc_block"\ncells = [2000, 2000, 2000]\n'
                    "[run]\nn_steps = 10\n")
    assert cli.main(["run", str(path), "-o", str(tmp_path / "out.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dshaft: error: an FCC block")
    assert "GiB" in err[0]


def test_a_run_that_cannot_fit_is_refused_naming_estimate_and_memory(monkeypatch):
    scene = scenes.fcc_block(cells=(3, 3, 3))
    need = memory.run_bytes(scene.config.n_particles, scene.config.n_bonds, 8,
                            stencil=True)
    monkeypatch.setattr(memory, "host_available", lambda: need // 2)
    with pytest.raises(MemoryLimitError, match=r"a run of 108 particles .* needs ~"
                       r"[0-9.]+ GiB of host memory, [0-9.]+ GiB available"):
        dshaft.run(scene, n_steps=10)
    monkeypatch.setattr(memory, "host_available", lambda: 2 * need)
    assert dshaft.run(scene, n_steps=2).summary["n_steps"] == 2


def test_estimates_grow_with_the_scene_and_fit_small_ones():
    small = memory.run_bytes(1000, 6000, 8, stencil=True)
    assert memory.run_bytes(2000, 12000, 8, stencil=True) > small
    assert memory.run_bytes(1000, 6000, 8, stencil=False, rotations=True) > small
    assert memory.run_bytes(1000, 6000, 4, stencil=True) < small
    assert memory.host_available() is None or memory.host_available() > small
    assert memory.gib(3 * 2**30) == "3" and memory.gib(2500 * 2**30) == "2,500"


def test_bench_setup_rows():
    res = bench_setup.section(True, sizes=(32,), steps=10)
    (row,) = res["rows"]
    assert row["particles"] == 32 and row["ended_by"] in ("bound", "lanczos")
    assert row["setup_s"] > 0 and 0 < row["setup_share"] < 1
    assert row["run_1000_s"] == pytest.approx(row["setup_s"] + 1000 * row["step_s"])
    assert row["compiles"] >= 1 and "S = 10" in res["method"]
