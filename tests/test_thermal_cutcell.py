"""Cut cells (``dshaft.thermal.cut_cells``): fractions against exact volumes and
areas, symmetry planes, the network against a direct numpy assembly, heat balance,
the stability limit, smoothness in the radius, gradients, the cylinder cases at a
coarse level, the references they use, and the staircase grids left as they were.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft._util import cast
from dshaft.errors import InputError, StabilityError
from dshaft.lattice import HALF_VECTORS, SQRT2
from dshaft.thermal import conduction, cut_cells
from dshaft.thermal.config import plane_factors
from dshaft.thermal.geometry import build_grid
from dshaft.thermal.step import critical_dt
from dshaft.validation import reference
from dshaft.validation import thermal as vt

K, RHO_C = 2.0, 2.4e6


def _slice(radius=0.5, spacing=0.1, surface="cut", **kw):
    """A slice of a long cylinder: two lattice layers between symmetry planes."""
    return dshaft.scenes.thermal_cylinder(radius=radius, length=spacing / SQRT2,
                                          spacing=spacing, conductivity=K,
                                          surface=surface, **kw)


def _network(grid, k, h):
    """Dense (L, C, K_s, free-node flat indices) of the network straight from the
    grid's tables: ``C dT/dt = -L T + K_s T_air + Q`` over the nodes."""
    idx = np.flatnonzero(grid.node.reshape(-1))
    where = -np.ones(grid.node.size, np.int64)
    where[idx] = np.arange(len(idx))
    sites = np.indices(grid.shape).reshape(3, -1).T
    lap = np.zeros((len(idx), len(idx)))
    for b, v in enumerate(HALF_VECTORS):
        w = grid.bond_weight[b].reshape(-1)
        on = np.flatnonzero(w > 0)
        q = sites[on] + v
        for a in range(3):
            if grid.periodic[a]:
                q[:, a] %= grid.shape[a]
        i, j = where[on], where[np.ravel_multi_index(tuple(q.T), grid.shape)]
        g = w[on] * k * grid.spacing / (2 * SQRT2)
        np.add.at(lap, (i, i), g)
        np.add.at(lap, (j, j), g)
        np.add.at(lap, (i, j), -g)
        np.add.at(lap, (j, i), -g)
    area = grid.air_area.reshape(-1)[idx]
    depth = (np.zeros(len(idx)) if grid.air_depth is None
             else grid.air_depth.reshape(-1)[idx])  # staircase: on the surface
    # film in series with the depth; outside the surface the first-order form
    ks = np.where(depth >= 0, h * area / (1 + h * depth / k),
                  h * area * (1 - h * depth / k))
    lap[np.arange(len(idx)), np.arange(len(idx))] += ks
    cap = RHO_C * grid.weight.reshape(-1)[idx] * grid.spacing**3 / SQRT2
    return lap, cap, ks, idx


def _centre_after(grid, h, t):
    """Centre temperature at time t (s) of the network from 1 C into air at 0 C,
    exact in time (eigen-decomposition of the symmetric C^-1/2 L C^-1/2)."""
    lap, cap, _, idx = _network(grid, K, h)
    s = 1 / np.sqrt(cap)
    lam, vec = np.linalg.eigh(s[:, None] * lap * s[None, :])
    y = vec @ (np.exp(-lam * t) * (vec.T @ np.sqrt(cap)))
    centre = np.flatnonzero(idx == 0)[0]  # site (0, 0, 0), on the axis
    return float(s[centre] * y[centre])


# --- fractions -------------------------------------------------------------------


def test_plane_through_a_node_cuts_its_cell_in_half_any_orientation():
    rng = np.random.default_rng(3)
    unit = 0.07
    for _ in range(4):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        frac = cut_cells.cut_fractions(lambda p, n=n: p @ n, np.zeros((1, 3)), unit)
        # central symmetry: a plane through the centre halves the cell and each
        # pair of opposite faces sums to one whole face
        assert frac.volume[0] == pytest.approx(0.5, abs=1e-12)
        np.testing.assert_allclose(frac.face[0, :6] + frac.face[0, 6:], 1.0,
                                   atol=1e-12)


def test_fractions_of_a_slab_sum_to_its_volume_and_faces():
    # A slab |z - c| < H over the 2 u x 2 u period of a column of cells: the cells
    # tile space, so their fractions sum to the slab's volume and its two faces.
    unit = 0.07
    rng = np.random.default_rng(5)
    for _ in range(3):
        centre, half = rng.uniform(-unit, unit), rng.uniform(1.3, 3.7) * unit
        idx = np.indices((2, 2, 21)).reshape(3, -1).T - np.array([0, 0, 10])
        sites = unit * idx[idx.sum(1) % 2 == 0]
        frac = cut_cells.cut_fractions(
            lambda p, c=centre, h=half: np.abs(p[:, 2] - c) - h, sites, unit)
        period = (2 * unit) ** 2
        # ~1e-3 of a cell per cut cell: the worst case, a face parallel to the
        # sub-sample layers
        assert frac.volume.sum() * 2 * unit**3 == pytest.approx(period * 2 * half,
                                                                rel=1e-3)
        assert frac.area.sum() == pytest.approx(2 * period, rel=2e-3)


def test_plane_between_layers_reproduces_the_staircase_slab():
    # A (001) face half a layer above the top node layer: the staircase slab's
    # geometry (cells of the top layer whole, area d^2 per node), now with the
    # half layer between node and surface as a depth.
    d, layers = 0.1, 6
    u = d / SQRT2
    top = (layers - 1) * u
    common = {"periodic": (True, True, False)}
    stair = build_grid(d, (0, 0, 0), (2, 2, layers),
                       inside_fn=lambda p: np.ones(len(p), bool),
                       air_fn=lambda p: p[:, 2] > top + 1e-9, **common)
    # two layers more each side (an even shift keeps the lattice's parity)
    cut = build_grid(d, (0, 0, -2 * u), (2, 2, layers + 4),
                     distance_fn=lambda p: np.maximum(p[:, 2] - (top + u / 2),
                                                      -u / 2 - p[:, 2]), **common)
    sl = (slice(None), slice(None), slice(2, layers + 2))
    np.testing.assert_array_equal(cut.node[sl], stair.node)
    assert not cut.node[..., :2].any() and not cut.node[..., layers + 2:].any()
    np.testing.assert_allclose(cut.weight[sl], stair.weight, atol=2e-4)
    # faces touching the surface at a vertex: whole to ~2e-3 (the ramp's width)
    np.testing.assert_allclose(cut.bond_weight[(slice(None),) + sl],
                               stair.bond_weight, atol=3e-3)
    # both faces convect here, (2 u)^2 each over the 2 x 2 period (the staircase's
    # top face alone); a face parallel to the sub-sample layers is the smoothed
    # delta's worst case (~3e-3)
    assert stair.air_area.sum() == pytest.approx((2 * u) ** 2, rel=1e-12)
    assert cut.air_area.sum() == pytest.approx(2 * (2 * u) ** 2, rel=5e-3)
    for layer in (2, layers + 1):
        faced = cut.node[..., layer] & (cut.air_area[..., layer] > 0)
        assert faced.sum() == 2
        np.testing.assert_allclose(cut.air_depth[..., layer][faced], u / 2,
                                   rtol=1e-12)


@pytest.mark.parametrize("ends", ["insulated", "convective"])
def test_cylinder_volume_and_surface_sum_to_the_body(ends):
    radius, length, d = 0.5, 0.3, 0.05
    scene = dshaft.scenes.thermal_cylinder(radius=radius, length=length, spacing=d,
                                           ends=ends)
    g = scene.config.grid
    length = scene.config.dim("length")
    quarter = scene.config.symmetry_factor
    volume = quarter * g.weight.sum() * g.spacing**3 / SQRT2
    area = quarter * g.air_area.sum()
    side = 2 * math.pi * radius * length
    caps = 0.0 if ends == "insulated" else 2 * math.pi * radius**2
    assert volume == pytest.approx(math.pi * radius**2 * length, rel=2e-4)
    # the convective ends' edge circles smear the area by O(band width / R)
    assert area == pytest.approx(side + caps, rel=1e-3 if ends == "insulated" else 4e-3)
    # cut cells hold fractions of a cell
    fraction = (g.weight / _plane_share(g))[g.node]
    assert g.cut and ((fraction > 0.01) & (fraction < 0.99)).sum() > 10


def _plane_share(grid):
    """The symmetry planes' share of each site (1, 1/2, 1/4, 1/8)."""
    f = plane_factors(grid)
    return f[0][:, None, None] * f[1][None, :, None] * f[2][None, None, :]


def test_symmetry_planes_reduce_the_whole_cylinder_exactly():
    radius, d = 0.33, 0.1
    u = d / SQRT2
    n = int(np.ceil((radius + cut_cells.reach(u)) / u + 1e-9))
    dist = lambda p: np.hypot(p[:, 0], p[:, 1]) - radius
    mirror = {"mirror_low": (False, False, True), "mirror_high": (False, False, True)}
    whole = build_grid(d, (-(n - 1) * u, -(n - 1) * u, 0), (2 * n - 1, 2 * n - 1, 2),
                       distance_fn=dist, **mirror)
    quarter = build_grid(d, (0, 0, 0), (n, n, 2), distance_fn=dist,
                         mirror_low=(True, True, True),
                         mirror_high=(False, False, True))
    sub = (slice(n - 1, None), slice(n - 1, None), slice(None))
    planes_xy = _plane_share(quarter) / _plane_share(whole)[sub]  # x = 0, y = 0
    np.testing.assert_array_equal(whole.node[sub], quarter.node)
    np.testing.assert_allclose(whole.weight[sub] * planes_xy, quarter.weight,
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(4 * quarter.air_area.sum(), whole.air_area.sum(),
                               rtol=1e-10)
    h, t = 20.0, 3 * 3600.0
    assert _centre_after_whole(whole, h, t, n) == pytest.approx(
        _centre_after(quarter, h, t), rel=1e-9)


def _centre_after_whole(grid, h, t, n):
    lap, cap, _, idx = _network(grid, K, h)
    s = 1 / np.sqrt(cap)
    lam, vec = np.linalg.eigh(s[:, None] * lap * s[None, :])
    y = vec @ (np.exp(-lam * t) * (vec.T @ np.sqrt(cap)))
    centre = np.flatnonzero(idx == np.ravel_multi_index((n - 1, n - 1, 0),
                                                        grid.shape))[0]
    return float(s[centre] * y[centre])


# --- the network on a cut grid ---------------------------------------------------


def test_step_is_the_network_of_the_grid_tables():
    scene = _slice(spacing=0.1, h_conv=20.0, heat_rate=700.0, ambient_temperature=5.0)
    g = scene.config.grid
    rng = np.random.default_rng(0)
    temp = np.where(g.node, 10 + 5 * rng.random(g.shape), 0.0)
    state = scene.state._replace(temperature=temp)
    sim = dshaft.make_simulator(scene.config, scene.params)
    params = cast(scene.params, jnp.float64)
    dt = 100.0
    inc = sim.forces(params, sim.pack(params, cast(state, jnp.float64)), dt)
    lap, cap, ks, idx = _network(g, K, 20.0)
    t = temp.reshape(-1)[idx]
    q = 700.0 * g.weight.reshape(-1)[idx] * g.spacing**3 / SQRT2
    expect = dt * (-lap @ t + ks * 5.0 + q) / cap
    np.testing.assert_allclose(np.asarray(inc.temperature).reshape(-1)[idx], expect,
                               rtol=1e-11, atol=1e-13)
    # the bonds the kernel forms are the grid's own table (face fractions)
    weights = conduction.neighbour_weights(g)
    np.testing.assert_array_equal(weights[:6], g.bond_weight)
    assert ((g.bond_weight > 0) & (g.bond_weight < 0.999)).any()


def test_heat_is_conserved_to_round_off():
    scene = _slice(spacing=0.1, h_conv=20.0, heat_rate=1000.0, initial_temperature=30.0,
                   ambient_temperature=10.0)
    res = dshaft.run(scene, duration=2 * 86400.0, sample_every=6 * 3600.0,
                     dtype="float64")
    stored = np.abs(np.asarray(res.energy["stored"])).max()
    assert np.abs(np.asarray(res.energy["balance_error"])).max() < 1e-12 * stored
    assert np.asarray(res.energy["convected"])[-1] < 0  # it did cool


def test_stability_limit_is_sane_and_exact():
    for spacing in (0.1, 0.05):
        scene = _slice(spacing=spacing, h_conv=20.0)
        g = scene.config.grid
        limit = critical_dt(scene.config, scene.params, "float64")
        bulk = g.spacing**2 * RHO_C / (6 * K)
        # small cells merged: the limit stays a fair fraction of the bulk one
        assert 0.4 * bulk < limit < bulk
        lap, cap, _, _ = _network(g, K, 20.0)
        assert limit == pytest.approx(np.min(cap / np.diag(lap)), rel=1e-12)
    with pytest.raises(StabilityError):
        dshaft.run(scene, duration=10 * limit, sample_every=5 * limit, dt=1.1 * limit,
                   dtype="float64")


def test_surface_conductance_is_the_series_film():
    h, a, k = 25.0, 0.01, 2.0
    for depth in (0.0, 0.02):
        series = 1 / (1 / (h * a) + depth / (k * a))
        assert float(conduction.surface_conductance(h, a, jnp.asarray(depth), k)) == (
            pytest.approx(series, rel=1e-14))
    # outside: value and slope continuous at the surface, finite for any h
    f = lambda x: conduction.surface_conductance(h, a, x, k)
    for x in (-1e-7, 1e-7):
        assert float(f(x)) == pytest.approx(h * a, rel=1e-5)
    assert float(jax.grad(f)(-1e-9)) == pytest.approx(float(jax.grad(f)(1e-9)),
                                                      rel=1e-6)
    assert np.isfinite(float(conduction.surface_conductance(1e9, a, -0.01, k)))
    assert conduction.surface_conductance(h, a, None, k) == h * a


def test_centre_temperature_is_smooth_in_the_radius():
    # R swept over one spacing at 5 nodes per radius: the cut-cell network's
    # centre temperature rises steadily; the staircase's stands still and jumps.
    d, h = 0.1, 20.0
    t = 0.5 * 0.5**2 * RHO_C / K
    radii = np.linspace(0.5, 0.5 + d, 11)
    cut = np.array([_centre_after(_slice(r, d).config.grid, h, t) for r in radii])
    stair = np.array([_centre_after(_slice(r, d, "staircase").config.grid, h, t)
                      for r in radii])
    exact = np.array([reference.cylinder_cooling(0.0, K / RHO_C * t / r**2,
                                                 h * r / K) for r in radii])
    step, mean = np.diff(cut), (exact[-1] - exact[0]) / (len(radii) - 1)
    assert step.min() > 0.6 * mean and step.max() < 1.4 * mean
    assert np.abs(cut / exact - 1).max() < 0.015  # 5 nodes per radius, Bi 5-6
    stair_step = np.diff(stair)
    assert stair_step.min() < 0.1 * mean or stair_step.max() > 2 * mean


def test_gradients_match_finite_differences():
    # d(centre temperature after 30 steps)/d(h, k, rho c) through the cut-cell
    # network (the film in series with the depth depends on h and k)
    scene = _slice(spacing=0.1, h_conv=20.0, heat_rate=500.0, initial_temperature=20.0)
    sim = dshaft.make_simulator(scene.config, scene.params)
    base = cast(scene.params, jnp.float64)
    state = cast(scene.state, jnp.float64)
    dt = 0.5 * critical_dt(scene.config, scene.params, "float64")
    names = ("h_conv", "k_u", "rho_c")

    @jax.jit
    def centre(values):
        params = dict(base, **values)
        carry = jax.lax.fori_loop(0, 30, lambda i, c: sim.step(params, c, dt),
                                  sim.pack(params, state))
        return sim.unpack(params, carry).temperature[0, 0, 0]

    x0 = {n: jnp.asarray(float(scene.params[n])) for n in names}
    grad = jax.jacfwd(centre)(x0)  # forward mode: three inputs, one output
    for name, value in x0.items():
        step = 1e-5 * abs(float(value))
        fd = (float(centre(dict(x0, **{name: value + step})))
              - float(centre(dict(x0, **{name: value - step})))) / (2 * step)
        assert abs(fd) > 0, name
        assert float(grad[name]) == pytest.approx(fd, rel=1e-6), name


# --- the validation cases at a coarse level --------------------------------------


def test_cylinder_cases_at_five_nodes_per_radius():
    # the validation's runs (dshaft.run, both problems) at half its resolution;
    # the staircase is off by 7-33 % there (the full validation's table)
    for problem, err in vt.cylinder_errors(5, dtype="float64").items():
        assert np.abs(err).max() < 0.01, problem


# --- references ------------------------------------------------------------------


def test_bessel_functions_and_eigenvalues_against_tables():
    # Abramowitz & Stegun table 9.1; Incropera table 5.1 (infinite cylinder)
    assert reference.bessel_j(0, 1.0) == pytest.approx(0.7651976865579666, abs=1e-14)
    assert reference.bessel_j(1, 1.0) == pytest.approx(0.4400505857449335, abs=1e-14)
    assert reference.bessel_j(0, 10.0) == pytest.approx(-0.2459357644513483,
                                                        abs=1e-14)
    assert abs(reference.bessel_j(0, 2.404825557695773)) < 1e-14
    assert abs(reference.bessel_j(1, 3.831705970207512)) < 1e-14
    for biot, zeta1, c1 in ((1.0, 1.2558, 1.2071), (5.0, 1.9898, 1.5029),
                            (100.0, 2.3809, 1.6015)):
        zeta = reference.cylinder_eigenvalues(biot, 4)
        assert zeta[0] == pytest.approx(zeta1, abs=1e-4)
        j0, j1 = reference.bessel_j(0, zeta), reference.bessel_j(1, zeta)
        np.testing.assert_allclose(zeta * j1, biot * j0, atol=1e-12)
        assert np.all(np.diff(zeta) > 2.5)  # one root per interval, none missed
        assert 2 * j1[0] / (zeta[0] * (j0[0]**2 + j1[0]**2)) == pytest.approx(
            c1, abs=1e-4)


def test_cylinder_series_limits():
    # early: the centre has not felt the surface; late: the one-term decay
    assert reference.cylinder_cooling(0.0, 0.01, 5.0) == pytest.approx(1.0, abs=1e-9)
    zeta = reference.cylinder_eigenvalues(2.0, 1)[0]
    j0, j1 = reference.bessel_j(0, zeta), reference.bessel_j(1, zeta)
    one = 2 * j1 / (zeta * (j0**2 + j1**2)) * math.exp(-zeta**2 * 2.0)
    assert reference.cylinder_cooling(0.0, 2.0, 2.0) == pytest.approx(one, rel=1e-9)
    # generation: q t / rho c at first, the steady profile at the end, and the
    # projection coefficients against a direct quadrature of theta_s J0 r
    args = {"radius": 0.5, "k": 2.0, "rho_c": 2.4e6, "q": 1000.0, "h": 20.0}
    assert reference.cylinder_generation(0.0, 600.0, **args) == pytest.approx(
        1000.0 * 600.0 / 2.4e6, rel=1e-9)
    steady = 1000.0 * (0.25 - 0.3**2) / 8.0 + 1000.0 * 0.5 / 40.0
    assert reference.cylinder_generation(0.3, 1e12, **args) == pytest.approx(
        steady, rel=1e-12)
    x, w = np.polynomial.legendre.leggauss(64)
    r = 0.25 * (x + 1)
    t_mid = 2.0e5
    lam = reference.cylinder_eigenvalues(5.0, 40) / 0.5
    theta_s = 1000.0 * (0.25 - r**2) / 8.0 + 1000.0 * 0.5 / 40.0
    j0 = reference.bessel_j(0, np.outer(lam, r))
    a = (j0 * theta_s * r * 0.25 * w).sum(1) / (j0**2 * r * 0.25 * w).sum(1)
    direct = (1000.0 * 0.25 / 8.0 + 12.5) - np.sum(
        a * np.exp(-lam**2 * (2.0 / 2.4e6) * t_mid))
    assert reference.cylinder_generation(0.0, t_mid, **args) == pytest.approx(
        direct, rel=1e-9)


# --- inputs and the staircase grids ----------------------------------------------


def test_bad_distance_functions_and_grids_are_refused():
    d = 0.1
    u = d / SQRT2
    ok = {"mirror_low": (True, True, True), "mirror_high": (False, False, True)}
    with pytest.raises(InputError, match="one finite signed distance"):
        build_grid(d, (0, 0, 0), (8, 8, 2), distance_fn=lambda p: np.zeros(3), **ok)
    with pytest.raises(InputError, match="one finite signed distance"):
        build_grid(d, (0, 0, 0), (8, 8, 2),
                   distance_fn=lambda p: np.full(len(p), np.nan), **ok)
    with pytest.raises(InputError, match="grow the grid"):  # R = 0.5 in 5 layers
        build_grid(d, (0, 0, 0), (5, 5, 2),
                   distance_fn=lambda p: np.hypot(p[:, 0], p[:, 1]) - 0.5, **ok)
    with pytest.raises(InputError, match="thinner than the lattice"):
        build_grid(d, (-3 * u, -3 * u, -3 * u), (7, 7, 7),
                   distance_fn=lambda p: np.linalg.norm(p - 0.5 * u, axis=1) - 0.1 * u)
    with pytest.raises(InputError, match="inside_fn and air_fn, or distance_fn"):
        build_grid(d, (0, 0, 0), (4, 4, 4))
    with pytest.raises(InputError, match="surface"):
        dshaft.scenes.thermal_cylinder(surface="smooth")


def test_planar_scenes_keep_their_staircase_grids():
    for scene in (dshaft.scenes.thermal_slab(spacing=0.2),
                  dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2),
                  _slice(surface="staircase")):
        g = scene.config.grid
        assert not g.cut and g.air_depth is None
        assert set(np.unique(g.bond_weight)) <= {0.0, 0.25, 0.5, 1.0}
        assert set(np.unique(g.weight)) <= {0.0, 0.125, 0.25, 0.5, 1.0}
