"""The thermal network: grid against the FCC lattice, the conduction pass against a
direct bond-by-bond sum, heat conservation, the stability limit, and the thermal
``Simulator`` that ``make_simulator`` returns."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft._util import cast
from dshaft.errors import InputError
from dshaft.lattice import HALF_VECTORS, SQRT2, fcc_box
from dshaft.rollout import CompiledRollout
from dshaft.scenes.thermal import periodic_block
from dshaft.thermal import Soil, conduction
from dshaft.thermal.config import device_geometry
from dshaft.thermal.geometry import build_grid
from dshaft.thermal.step import critical_dt


def test_grid_is_the_fcc_box_lattice():
    lat = fcc_box((3, 2, 4), 0.1)
    n = np.rint(lat.position.max(0) / (0.1 / math.sqrt(2))).astype(int) + 1
    grid = build_grid(0.1, (0, 0, 0), n, inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: np.zeros(len(p), bool))
    ours = {tuple(np.round(p, 9)) for p in grid.node_positions()}
    theirs = {tuple(np.round(p, 9)) for p in lat.position}
    assert ours == theirs
    assert int((grid.bond_weight > 0).sum()) == lat.n_bonds
    # the network's weights list every bond twice, the first six directions
    # exactly as the grid's bond table
    weights = conduction.neighbour_weights(grid)
    assert (weights > 0).sum() == 2 * lat.n_bonds
    np.testing.assert_array_equal(weights[:6], grid.bond_weight)


def test_symmetry_plane_weights_match_grid():
    scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2,
                                        soil=Soil(extent=0.6, depth_below_toe=0.4))
    grid = scene.config.grid
    weights = conduction.neighbour_weights(grid)
    np.testing.assert_array_equal(weights[:6], grid.bond_weight)
    assert set(np.unique(weights)) <= {0.0, 0.25, 0.5, 1.0} and 0.5 in weights
    assert grid.weight[0, 0, grid.shape[2] - 1 - (grid.shape[2] - 1) % 2] == 0.25


def test_surface_area_flat_face_exact_and_cylinder_close():
    d = 0.1
    u = d / math.sqrt(2)
    grid = build_grid(d, (0, 0, 0), (2, 2, 6),
                      inside_fn=lambda p: np.ones(len(p), bool),
                      air_fn=lambda p: p[:, 2] > 5 * u + 1e-9,
                      periodic=(True, True, False))
    assert grid.air_area.sum() == pytest.approx((2 * u) ** 2, rel=1e-12)
    scene = dshaft.scenes.thermal_cylinder(radius=0.9, length=0.5, spacing=0.05)
    cfg = scene.config
    lateral = 2 * math.pi * 0.9 * cfg.dim("length") / 4  # quarter model
    assert cfg.grid.air_area.sum() == pytest.approx(lateral, rel=0.03)


def _direct_flow(grid, k, temp):
    """sum_j G_ij (T_j - T_i) bond by bond from the grid's own bond table."""
    shape = np.array(grid.shape)
    flow = np.zeros(grid.shape)
    idx = np.indices(grid.shape).reshape(3, -1).T
    for b, h in enumerate(HALF_VECTORS):
        q = idx + h
        for a in range(3):
            if grid.periodic[a]:
                q[:, a] %= shape[a]
        w = grid.bond_weight[b].reshape(-1)
        on = w > 0
        p_i, q_i = tuple(idx[on].T), tuple(q[on].T)
        g = w[on] * grid.spacing / (2 * SQRT2) * 2 * k[p_i] * k[q_i] / (k[p_i] + k[q_i])
        heat = g * (temp[q_i] - temp[p_i])
        np.add.at(flow, p_i, heat)
        np.add.at(flow, q_i, -heat)
    return flow


def _fields(scene, seed):
    rng = np.random.default_rng(seed)
    shape = scene.config.grid.shape
    k = 1.0 + rng.random(shape)
    temp = 20.0 + 10.0 * rng.random(shape)
    geom = device_geometry(scene.config, jnp.float64)
    return k, temp, conduction.bond_factors(scene.config.grid, geom)


@pytest.mark.parametrize("builder", ["cylinder", "block"])
def test_flow_matches_a_direct_bond_sum_and_conserves_heat(builder):
    if builder == "cylinder":
        scene = dshaft.scenes.thermal_cylinder(radius=0.3, length=0.3, spacing=0.1)
    else:
        scene = periodic_block(3, 0.1, 2.0, 2.4e6)
    grid = scene.config.grid
    k, temp, bonds = _fields(scene, 0)
    flow = np.asarray(conduction.conduction(grid, jnp.asarray(k), jnp.asarray(temp),
                                            bonds))
    expected = _direct_flow(grid, k, temp)
    np.testing.assert_allclose(flow, expected, rtol=1e-12, atol=1e-12)
    # Each bond's two contributions are exact negatives: the total is round-off.
    assert abs(flow.sum()) < 1e-13 * np.abs(flow).sum()


def test_flow_with_a_live_box_equals_the_flow_formed_afresh():
    scene = dshaft.scenes.thermal_cylinder(radius=0.5, length=0.6, spacing=0.1)
    grid = scene.config.grid
    k0, temp, bonds = _fields(scene, 1)
    changed = ((2, 3), (1, 2), (3, 5))
    k1 = k0.copy()
    k1[tuple(slice(lo, hi) for lo, hi in changed)] *= 1.7  # k changes only there
    # The bonds held at the sites of ``live`` are formed afresh: the changed box
    # grown by one site (a bond held below the box can end in it).
    live = tuple((lo - 1, hi + 1) for lo, hi in changed)
    static = conduction.padded(conduction.conductances(grid, bonds, jnp.asarray(k0)),
                               grid.periodic)
    boxed = conduction.conduction(grid, jnp.asarray(k1), jnp.asarray(temp), bonds,
                                  static, live)
    np.testing.assert_allclose(np.asarray(boxed), _direct_flow(grid, k1, temp),
                               rtol=1e-12, atol=1e-12)
    stale = conduction.conduction(grid, jnp.asarray(k1), jnp.asarray(temp), bonds,
                                  static, None)
    assert not np.allclose(np.asarray(stale), np.asarray(boxed))


def test_critical_dt_is_the_bulk_limit():
    d, k, rho_c = 0.05, 2.0, 2.4e6
    scene = periodic_block(3, d, k, rho_c)
    # C / sum_j G = (rho c d^3/sqrt 2) / (12 k d/(2 sqrt 2)) = d^2 rho c / (6 k)
    assert critical_dt(scene.config, scene.params, "float64") == pytest.approx(
        d**2 * rho_c / (6 * k), rel=1e-12)
    limit32 = critical_dt(scene.config, scene.params, "float32")
    assert limit32 == pytest.approx(d**2 * rho_c / (6 * k), rel=1e-6)


def test_make_simulator_gives_the_thermal_network():
    scene = dshaft.scenes.thermal_slab(spacing=0.2)
    sim = dshaft.make_simulator(scene.config, scene.params)
    assert sim.backend == dshaft.Backend("thermal", "packed")
    assert sim.backend.reason == ""
    with pytest.raises(InputError, match="one kernel"):
        dshaft.make_simulator(scene.config, scene.params, kernel="stencil")
    bad = scene.state._replace(temperature=np.zeros(3))
    with pytest.raises(InputError, match="does not fit the grid"):
        sim.init(scene.params, bad)
    energies = sim.energies(scene.params, scene.state._replace(stored=np.float64(2.0)))
    assert energies["stored"] == 2.0 * scene.config.symmetry_factor
    assert set(energies) == {"generated", "convected", "fixed", "stored"}


def test_simulator_is_a_rollout_loop_that_compiles_once():
    scene = dshaft.scenes.thermal_cylinder(radius=0.3, length=0.3, spacing=0.1,
                                           heat_rate=500.0, initial_temperature=15.0)
    sim = dshaft.make_simulator(scene.config, scene.params)
    params, state = cast(scene.params, jnp.float64), cast(scene.state, jnp.float64)
    dt = 0.9 * critical_dt(scene.config, scene.params, "float64")

    def observe(p, s):
        return s.temperature[0, 0, 2]  # node (0, 0, 2): on the axis, z = 2 u

    compiled = CompiledRollout(sim, observe, 3, 4)
    final, obs = compiled(params, state, jnp.asarray(dt))
    res = dshaft.run(scene, duration=12 * dt, sample_every=4 * dt, dt=dt, method="scan",
                     probes=[(0.0, 0.0, 2 * scene.config.grid.unit)], dtype="float64")
    np.testing.assert_allclose(np.asarray(final.temperature),
                               np.asarray(res.final.state.temperature), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(obs), np.asarray(res.probes["temperature"])
                               [1:, 0], rtol=1e-12)
    assert float(final.generated) > 0 and float(final.time) == pytest.approx(12 * dt)
    again = cast(scene.with_params(k_u=1.5, heat_rate=800.0).params, jnp.float64)
    other, _ = compiled(again, state, jnp.asarray(dt))
    assert not np.allclose(np.asarray(other.temperature), np.asarray(final.temperature))
    assert compiled.traces == 1


def test_step_adds_the_increment():
    scene = dshaft.scenes.thermal_slab(spacing=0.2)
    sim = dshaft.make_simulator(scene.config, scene.params)
    params, state = cast(scene.params, jnp.float64), cast(scene.state, jnp.float64)
    carry = sim.pack(params, state)
    inc = sim.forces(params, carry, 60.0)
    after = sim.unpack(params, sim.step(params, carry, 60.0))
    for a, b, c in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(inc),
                       jax.tree_util.tree_leaves(after)):
        np.testing.assert_array_equal(np.asarray(a + b), np.asarray(c))
    assert float(after.time) == 60.0 and float(inc.generated) > 0
