"""The sub-lattice layout a compiled thermal chunk computes in (``thermal.packed``):
moving arrays there and back, the packed conductances and flow against the dense
ones, the packed increment against a dense step written out here, the chunk's plan,
and gradients through the boxed ("correct") path against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft._util import cast
from dshaft.errors import InputError
from dshaft.scenes.thermal import periodic_block
from dshaft.thermal import Soil, conduction, hydration, packed
from dshaft.thermal import run as thermal_run
from dshaft.thermal.air import air_temperature
from dshaft.thermal.config import device_geometry, full_box
from dshaft.thermal.materials import (
    hydration_degree,
    node_properties,
    prepare_fields,
)
from dshaft.thermal.step import chunk_plan, hydration_box


@pytest.mark.parametrize("shape", [(4, 6, 8), (5, 3, 7), (1, 2, 3)])
def test_pack_and_unpack_are_inverse_on_the_even_sites(shape):
    rng = np.random.default_rng(0)
    x = rng.normal(size=shape)
    even = np.indices(shape).sum(0) % 2 == 0
    p = packed.pack(jnp.asarray(x), fill=7.0)
    assert p.shape == (4,) + packed.cells(shape)
    np.testing.assert_array_equal(np.asarray(packed.unpack(p, shape)),
                                  np.where(even, x, 0.0))
    # every even site once, extension sites (beyond an odd axis) hold the fill
    assert np.isclose(np.asarray(p).sum(), x[even].sum() + 7.0 * (p.size - even.sum()))
    flat = np.flatnonzero(even)
    np.testing.assert_array_equal(np.asarray(p).reshape(-1)[packed.flat_index(shape,
                                                                              flat)],
                                  x.reshape(-1)[flat])
    # a box: its cells, their mask, and unpack_into keeping the odd sites
    box = ((1, 3), (0, 2), (2, 5)) if min(shape) > 2 else ((0, 1), (0, 2), (1, 3))
    cbox = packed.cell_box(box)
    sub = packed.pack(jnp.asarray(x), 0.0, cbox)
    mask = packed.box_mask(shape, box)
    whole = np.asarray(p)[(slice(None),) + tuple(slice(lo, hi) for lo, hi in cbox)]
    np.testing.assert_array_equal(np.asarray(sub)[mask], whole[mask])
    assert mask.sum() == even[tuple(slice(lo, hi) for lo, hi in box)].sum()
    base = rng.normal(size=shape)
    out = np.asarray(packed.unpack_into(jnp.asarray(base), sub + 1.0, cbox))
    region = np.zeros(shape, bool)
    region[tuple(slice(2 * lo, 2 * hi) for lo, hi in cbox)] = True
    np.testing.assert_array_equal(out[~(region & even)], base[~(region & even)])
    np.testing.assert_array_equal(out[region & even], x[region & even] + 1.0)


def test_neighbour_tables_are_the_half_vectors():
    from dshaft.lattice import HALF_VECTORS, sublattice
    assert packed.BASES == sublattice._basis(0)  # the mechanics stencil's bases
    for b, offset in enumerate(packed.BASES):
        for h, v in enumerate(HALF_VECTORS):
            for table, sign in ((packed.FORWARD, 1), (packed.BACKWARD, -1)):
                other, delta = table[b][h]
                q = 2 * np.asarray(delta) + np.asarray(packed.BASES[other])
                np.testing.assert_array_equal(q, np.asarray(offset) + sign * v)


def _random(scene, seed):
    rng = np.random.default_rng(seed)
    shape = scene.config.grid.shape
    geom = device_geometry(scene.config, jnp.float64)
    return (1.0 + rng.random(shape), 20.0 + 10.0 * rng.random(shape),
            conduction.bond_factors(scene.config.grid, geom))


@pytest.mark.parametrize("builder", ["cylinder", "block", "shaft"])
def test_packed_flow_equals_the_dense_flow(builder):
    if builder == "cylinder":  # odd sizes: extension sites
        scene = dshaft.scenes.thermal_cylinder(radius=0.3, length=0.3, spacing=0.1)
    elif builder == "block":  # periodic
        scene = periodic_block(3, 0.1, 2.0, 2.4e6)
    else:  # symmetry planes
        scene = dshaft.scenes.drilled_shaft(length=1.0, spacing=0.2,
                                            soil=Soil(extent=0.4, depth_below_toe=0.4))
    grid = scene.config.grid
    k, temp, bonds = (jnp.asarray(a) for a in _random(scene, 2))
    dense_g = conduction.conductances(grid, bonds, k)
    dense = conduction.conduction(grid, k, temp, bonds)
    inner = (slice(None),) + (slice(1, -1),) * 3
    k_p = packed.pack(k, 1.0)
    g_p = conduction.sublattice_conductances(packed.pack(bonds[inner]),
                                             packed.pad(k_p, grid.periodic, 1.0), k_p)
    np.testing.assert_allclose(np.asarray(g_p), np.asarray(packed.pack(dense_g)),
                               rtol=1e-15, atol=0.0)
    t_p = packed.pack(temp)
    flow = conduction.sublattice_flow(packed.pad(g_p, grid.periodic),
                                      packed.pad(t_p, grid.periodic), t_p)
    np.testing.assert_allclose(np.asarray(packed.unpack(flow, grid.shape)),
                               np.where(grid.node, np.asarray(dense), 0.0),
                               rtol=1e-13, atol=1e-12)
    assert abs(float(flow.sum())) < 1e-13 * float(jnp.abs(flow).sum())


def _dense_increment(config, params, state, dt, box):
    """One step on the dense grid, every conductance formed afresh (the formulation
    of ``step``'s docstring, without its boxes' bookkeeping)."""
    grid = config.grid
    geom = device_geometry(config, jnp.float64)
    fields = prepare_fields(config, params, geom)
    temp, alpha = state.temperature, state.hydration
    inside = np.zeros(grid.shape, bool)
    inside[tuple(slice(lo, hi) for lo, hi in box)] = True
    rate = hydration.age_rate(temp, params["E"], config.reference_temperature)
    d_age = jnp.where(inside, rate * dt, 0.0)
    d_alpha = jnp.where(inside, hydration_degree(config, params,
                                                 state.equivalent_age + d_age) - alpha,
                        0.0)
    heat = jnp.where(inside, (params["H_u"] * params["binder"] * d_alpha
                              + params["heat_rate"] * dt) * fields.phi * fields.volume,
                     0.0)
    k, rho_c = node_properties(config, params, fields, temp, alpha)
    flow = conduction.conduction(grid, k, temp, fields.bonds)
    air = air_temperature(config, params, state.time)
    conv = conduction.surface_conductance(params["h_conv"], geom.area,
                                          geom.air_depth, k) * (air - temp)
    capacity = rho_c * fields.volume
    free = np.asarray(grid.node & ~grid.fixed)
    d_temp = jnp.where(free, ((flow + conv) * dt + heat) / jnp.where(free, capacity,
                                                                     1.0), 0.0)
    fixed = grid.node & grid.fixed
    return {"temperature": d_temp, "equivalent_age": d_age, "hydration": d_alpha,
            "generated": jnp.sum(jnp.where(free, heat, 0.0)),
            "convected": jnp.sum(jnp.where(free, conv, 0.0)) * dt,
            "fixed": -jnp.sum(jnp.where(fixed, flow, 0.0)) * dt,
            "stored": jnp.sum(capacity * d_temp)}


@pytest.mark.parametrize("whole", [False, True])
def test_packed_increment_equals_a_dense_step(whole):
    scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2,
                                        soil=Soil(extent=0.6, depth_below_toe=0.6))
    config = scene.config
    box = full_box(config) if whole else None
    plan = chunk_plan(config, box)
    assert plan.conduction == ("form" if whole else "correct")
    # a state part-way through curing: alpha, age and temperature all vary
    params = cast(scene.params, jnp.float64)
    rng = np.random.default_rng(3)
    shape = config.grid.shape
    age = 2e4 * (1.0 + rng.random(shape))
    state = cast(scene.state, jnp.float64)._replace(
        temperature=jnp.asarray(20.0 + 15.0 * rng.random(shape)),
        equivalent_age=jnp.asarray(age),
        hydration=hydration_degree(config, params, jnp.asarray(age)),
        time=jnp.asarray(5e4))
    sim = dshaft.make_simulator(config, params)
    dt = 600.0
    inc = jax.jit(lambda p, s: sim.forces(p, sim.pack(p, s, None, box), dt))(params,
                                                                            state)
    hydrating = full_box(config) if whole else hydration_box(config)
    ref = jax.jit(lambda p, s: _dense_increment(config, p, s, dt, hydrating))(params,
                                                                            state)
    node = config.grid.node
    for name in ("temperature", "equivalent_age", "hydration"):
        ours = np.asarray(getattr(inc, name))[node]
        theirs = np.asarray(ref[name])[node]
        assert np.abs(theirs).max() > 0, name
        np.testing.assert_allclose(ours, theirs, rtol=1e-11,
                                   atol=1e-13 * np.abs(theirs).max(), err_msg=name)
    for name in ("generated", "convected", "fixed", "stored"):
        assert float(getattr(inc, name)) == pytest.approx(float(ref[name]), rel=1e-11,
                                                          abs=1e-9), name


def test_chunk_plans_of_the_scenes():
    slab = dshaft.scenes.thermal_slab(spacing=0.2).config
    assert chunk_plan(slab).conduction == "static" and chunk_plan(slab).whole
    shaft = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2).config
    plan = chunk_plan(shaft)
    assert plan.conduction == "correct" and not plan.whole
    assert plan.local == packed.cell_box(hydration_box(shaft))
    assert len(plan.fixed) == int((shaft.grid.node & shaft.grid.fixed).sum())


def test_an_odd_periodic_axis_is_refused():
    with pytest.raises(InputError, match="periodic with n=5"):
        packed.check_grid((4, 5, 6), (False, True, False))


def _shaft_for_gradients():
    scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2, interface_width=0.5,
                                        soil=Soil(extent=0.6, depth_below_toe=0.6))
    assert chunk_plan(scene.config).conduction == "correct"
    assert thermal_run.run_box(scene.config, scene.params) is None
    return scene


def _finite_difference(f, x0, name):
    h = 1e-5 * abs(float(x0[name]))
    up, down = dict(x0), dict(x0)
    up[name], down[name] = x0[name] + h, x0[name] - h
    return (float(f(up)) - float(f(down))) / (2 * h)


def _check_gradients(f, x0):
    grad = jax.grad(f)(x0)
    for name in x0:
        fd = _finite_difference(f, x0, name)
        assert abs(fd) > 0, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-5), name


def test_boxed_step_derivatives_match_finite_differences():
    """k_u, H_u, soil_k with the radius concrete: the nominal box, the start's
    conductances plus their change in it ("correct"), through ``sim.step``; forward
    mode here (its reverse mode compiles for half a minute: the slow test below
    runs it through ``dshaft.run``)."""
    scene = _shaft_for_gradients()
    config = scene.config
    sim = dshaft.make_simulator(config, scene.params)
    base, state = cast(scene.params, jnp.float64), cast(scene.state, jnp.float64)
    idx = thermal_run.probe_nodes(config, [(0.0, 0.0, -1.0), (0.55, 0.0, -1.0)])

    def f(values):
        params = dict(base, **values)
        carry = jax.lax.fori_loop(0, 6, lambda i, c: sim.step(params, c, 3600.0),
                                  sim.pack(params, state))
        temp = sim.unpack(params, carry).temperature.reshape(-1)[idx]
        return temp[0] + 2.0 * temp[1]

    x0 = {n: jnp.asarray(float(scene.params[n])) for n in ("k_u", "H_u", "soil_k")}
    tangent = jax.jit(lambda x, v: jax.jvp(f, (x,), (v,))[1])
    value = jax.jit(f)
    for name in x0:
        v = {n: jnp.asarray(float(n == name)) for n in x0}
        fd = _finite_difference(value, x0, name)
        assert abs(fd) > 0, name
        assert float(tangent(x0, v)) == pytest.approx(fd, rel=1e-5), name


@pytest.mark.slow
def test_boxed_run_gradients_match_finite_differences():
    """The same through ``dshaft.run`` (diffrax, checkpointed adjoint)."""
    scene = _shaft_for_gradients()
    probes = [(0.0, 0.0, -1.0), (0.55, 0.0, -1.0)]

    def f(values):
        res = dshaft.run(scene.with_params(**values), duration=8 * 3600.0,
                         sample_every=4 * 3600.0, dt=3600.0, probes=probes)
        temp = res.probes["temperature"]
        return temp[-1, 0] + 2.0 * temp[-1, 1]

    _check_gradients(f, {n: jnp.asarray(float(scene.params[n]))
                         for n in ("k_u", "H_u", "soil_k")})


@pytest.mark.parametrize("planes", [
    ((False, False, False), (True, True, False), (False, False, False)),
    ((False, False, False), (True, False, True), (False, True, True)),
    ((True, True, False), (False, False, False), (False, False, True))])
def test_staircase_area_equals_the_per_node_neighbour_table(planes):
    """``geometry._staircase_area`` (separable neighbour maps, boundary rows only)
    against the (*shape, 12, 3) table of every site's reflected neighbours."""
    from dshaft.thermal import geometry
    periodic, low, high = planes
    shape = (6, 4, 7)
    unit = 0.1
    idx = np.indices(shape).transpose(1, 2, 3, 0)
    rng = np.random.default_rng(4)
    node = (idx.sum(-1) % 2 == 0) & (rng.random(shape) < 0.8)

    def air(p):  # air above a sloping plane
        return p[:, 2] + 0.3 * p[:, 0] > 0.35

    q, in_range = geometry._neighbours(idx, periodic, low, high)
    qc = np.clip(q, 0, np.array(shape) - 1)
    is_node = in_range & node[qc[..., 0], qc[..., 1], qc[..., 2]]
    missing = np.zeros(shape + (12,), bool)
    for k in range(12):
        outside = node & ~is_node[..., k]
        missing[..., k][outside] = air(unit * q[..., k, :][outside])
    expected = geometry.surface_area(missing.astype(float), unit * np.sqrt(2.0))
    ours = geometry._staircase_area(node, idx, np.zeros(3), unit, air, periodic, low,
                                    high)
    assert (expected > 0).sum() > 5
    np.testing.assert_array_equal(ours, expected)
