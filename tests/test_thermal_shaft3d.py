"""The drilled shaft in full 3-D (issue 12, forward model): full against quarter,
sectors of the radius, the sub-cell concrete fraction against exact volumes, its
smoothness and gradient in the radius, layered (dipping) soil, interpolating probes
and the errors of bad input."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from dshaft.thermal import Soil, SoilLayer, fraction, probes
from dshaft.thermal.config import device_geometry
from dshaft.thermal.materials import check_radius, concrete_fraction, prepare_fields

SOIL = Soil(extent=0.6, depth_below_toe=0.6)
SMALL = {"length": 2.0, "spacing": 0.2, "soil": SOIL}


def _run(scene, points, hours=6, **kwargs):
    return dshaft.run(scene, duration=hours * 3600.0, sample_every=3 * 3600.0,
                      dt=3600.0, probes=points, **kwargs)


def _quarter_in_full(quarter, full, field_q, field_f):
    """The full model's field on the quarter's sites (x, y >= 0), and the quarter's."""
    nx = quarter.config.grid.shape[0]
    node = quarter.config.grid.node
    return np.asarray(field_f)[nx - 1:, nx - 1:][node], np.asarray(field_q)[node]


def test_full_model_matches_the_quarter_for_a_symmetric_shaft():
    quarter = dshaft.scenes.drilled_shaft(**SMALL)
    full = dshaft.scenes.drilled_shaft(symmetry="full", **SMALL)
    assert full.config.symmetry_factor == 1.0 and quarter.config.symmetry_factor == 4
    assert full.n_particles > 3 * quarter.n_particles
    # Probes anywhere in the body: the quarter mirrors them in.
    points = [(0.0, 0.0, -1.0), (0.45, 0.1, -1.0), (-0.45, -0.1, -1.3),
              (0.1, -0.5, -0.3)]
    rq, rf = _run(quarter, points), _run(full, points)
    tq, tf = (np.asarray(r.probes["temperature"]) for r in (rq, rf))
    assert tq[-1, 0] > 30.0  # it cured
    np.testing.assert_allclose(tf, tq, rtol=1e-13)
    a, b = _quarter_in_full(quarter, full, rq.final.state.temperature,
                            rf.final.state.temperature)
    np.testing.assert_allclose(a, b, rtol=1e-13)
    for term in ("generated", "convected", "fixed", "stored"):
        assert float(rf.energy[term][-1]) == pytest.approx(
            float(rq.energy[term][-1]), rel=1e-11), term
    for key in ("peak_temperature", "max_difference", "max_difference_z"):
        assert rf.summary[key] == pytest.approx(rq.summary[key], rel=1e-12), key
    # the full model's summary pairs look along four half-axes
    assert full.config.centre_nodes.size == 4 * quarter.config.centre_nodes.size
    # The run's probes are the field interpolated at the points given (a point
    # between nodes reads neither node) from the sites the chunks record.
    np.testing.assert_array_equal(rq.probes["points"], points)
    want = dshaft.thermal.sample(quarter.config, rq.final.state.temperature, points)
    np.testing.assert_allclose(tq[-1], want, rtol=1e-13)
    sites = dshaft.thermal.run.probe_nodes(quarter.config, points)
    assert np.array_equal(sites, probes.stencil(quarter.config, points).sites)
    assert len(sites) > 4 * len(points)


def test_sectors_with_equal_radii_are_the_shaft_without_sectors():
    for symmetry in ("quarter", "full"):
        plain = dshaft.scenes.drilled_shaft(symmetry=symmetry, **SMALL)
        for sectors in (4, 8, [0.0, 90.0, 180.0, 270.0]):
            scene = dshaft.scenes.drilled_shaft(symmetry=symmetry, sectors=sectors,
                                                **SMALL)
            n_s = 4 if sectors != 8 else 8
            assert scene.params["radius"].shape == (plain.config.grid.shape[2], n_s)
            np.testing.assert_allclose(scene.config.concrete, plain.config.concrete,
                                       rtol=0, atol=1e-14)
    # Any angles in full 3-D, and an asymmetric profile changes phi on one side only.
    scene = dshaft.scenes.drilled_shaft(symmetry="full", sectors=[10.0, 100.0, 250.0],
                                        **SMALL)
    geom = device_geometry(scene.config, jnp.float64)
    radius = np.asarray(scene.params["radius"]).copy()
    phi0 = np.asarray(concrete_fraction(scene.config, scene.params, geom))
    np.testing.assert_allclose(phi0, plain.config.concrete, atol=1e-14)
    radius[:, 0] += 0.1  # wider at 10 degrees: more concrete at +x, none at -x
    phi = np.asarray(concrete_fraction(scene.config, {"radius": radius}, geom))
    pos = scene.config.grid.positions()
    gain = phi - phi0
    assert gain.min() >= -1e-15 and gain[pos[..., 0] > 0.4].sum() > 1.0
    assert np.abs(gain[pos[..., 0] < -0.4]).max() == 0.0


def test_quarter_sectors_use_the_mirror_symmetric_profile():
    quarter = dshaft.scenes.drilled_shaft(sectors=8, **SMALL)
    full = dshaft.scenes.drilled_shaft(symmetry="full", sectors=8, **SMALL)
    # radii symmetric about x = 0 and y = 0: sectors 1, 3, 5, 7 (45 + 90 k) alike
    radius = np.asarray(quarter.params["radius"]).copy()
    radius[:, [1, 3, 5, 7]] += 0.05
    radius[:, [2, 6]] -= 0.03
    phi_q = concrete_fraction(quarter.config, {"radius": radius},
                              device_geometry(quarter.config, jnp.float64))
    phi_f = concrete_fraction(full.config, {"radius": radius},
                              device_geometry(full.config, jnp.float64))
    a, b = _quarter_in_full(quarter, full, phi_q, phi_f)
    np.testing.assert_allclose(a, b, atol=1e-14)
    assert np.abs(a - quarter.config.concrete[quarter.config.grid.node]).max() > 0.1
    check_radius(quarter.config, {"radius": radius})  # symmetric: accepted


def _cut_volume(c, u=1.0):
    """Exact volume of the rhombic dodecahedron |x|+|y|, |y|+|z|, |x|+|z| <= u
    below the plane x = c: its section is 4a^2, less 2 (2a - u)^2 once a = u - |x|
    exceeds u/2; quadratic between the breaks, so Simpson's rule is exact."""
    def area(x):
        a = u - np.abs(x)
        return 4 * a * a - np.where(a > u / 2, 2 * (2 * a - u) ** 2, 0.0)

    breaks = np.array([-u, -u / 2, 0.0, u / 2, u])
    total = 0.0
    for lo, hi in itertools.pairwise(breaks):
        hi = min(hi, c)
        if hi > lo:
            total += (hi - lo) / 6 * (area(lo) + 4 * area((lo + hi) / 2) + area(hi))
    return total


def test_cell_fraction_matches_exact_plane_cuts_and_cylinder_volumes():
    off, w = fraction.cell_samples()
    assert len(w) == 88 and w.sum() == pytest.approx(1.0, abs=1e-15)
    assert _cut_volume(1.0) == pytest.approx(2.0, rel=1e-14)  # 2 u^3
    # A plane x = c across the cell (u = 1), smoothstep of the default width
    # (interface_width 0.25 d): the cell's exact fraction to a few per cent.
    width = 0.25 * math.sqrt(2)
    cuts = np.linspace(-0.9, 0.9, 37)
    est = np.array([(w * fraction.smoothstep((c - off[:, 0]) / width, np)).sum()
                    for c in cuts])
    exact = np.array([_cut_volume(c) / 2.0 for c in cuts])
    assert np.abs(est - exact).max() < 0.03
    assert abs(np.mean(est - exact)) < 3e-3
    # The shaft's cells: pi R^2 per unit length in the layers away from head and
    # toe, pi R^2 (L + u/2) in all (the head layer holds whole cells).
    for spacing in (0.2, 0.1):
        scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=spacing, soil=SOIL)
        cfg = scene.config
        g = cfg.grid
        volume = g.spacing ** 3 / math.sqrt(2) * cfg.symmetry_factor
        phi = cfg.concrete * g.weight
        z = g.positions()[0, 0, :, 2]
        mid = (z > -1.5) & (z < -0.5)
        ring = phi[..., mid].sum() * volume / (math.pi * 0.36 * mid.sum() * g.unit)
        assert ring == pytest.approx(1.0, abs=1e-3)
        assert phi.sum() * volume == pytest.approx(math.pi * 0.36 * (2.0 + g.unit / 2),
                                                   rel=5e-3)
        assert cfg.concrete.min() >= 0.0 and cfg.concrete.max() <= 1.0 + 1e-15


LAYERS = [Soil(extent=0.5, depth_below_toe=0.4, conductivity=1.2),
          SoilLayer(top=0.4, conductivity=2.5, heat_capacity=2.4e6, dip=20.0)]


def _wire_fn():
    """(scene, wire(dr, soil_k)): the temperature after 6 h at a wire 0.15 m inside
    a full shaft with 4 sectors in dipping two-layer soil, the sector at 0 degrees
    widened by dr (m)."""
    scene = dshaft.scenes.drilled_shaft(length=1.0, spacing=0.2, symmetry="full",
                                        sectors=4, soil=LAYERS)
    onto = jnp.asarray([1.0, 0.0, 0.0, 0.0])

    def wire(dr, soil_k):
        radius = jnp.asarray(scene.params["radius"]) + dr * onto
        res = dshaft.run(scene.with_params(radius=radius, soil_k=soil_k),
                         duration=6 * 3600.0, sample_every=6 * 3600.0, dt=3600.0,
                         probes=[(0.45, 0.0, -0.5)])
        return res.probes["temperature"][-1, 0]

    return scene, wire


def test_wire_temperature_is_smooth_in_a_sector_radius():
    scene, wire = _wire_fn()
    k0 = jnp.asarray(scene.params["soil_k"])
    # Over one lattice spacing (0.2 m) of the radius: smooth and monotone.
    temps = np.array([float(wire(dr, k0)) for dr in np.linspace(-0.1, 0.1, 11)])
    slope = np.diff(temps)
    assert np.all(slope > 0)
    assert np.abs(np.diff(slope)).max() < 0.25 * np.abs(slope).max()


def test_concrete_fraction_gradient_matches_finite_differences():
    scene, _ = _wire_fn()
    cfg = scene.config
    geom = device_geometry(cfg, jnp.float64)
    weights = jnp.asarray(np.random.default_rng(5).uniform(size=cfg.grid.shape))

    def total(radius):
        return jnp.sum(weights * concrete_fraction(cfg, {"radius": radius}, geom))

    r0 = jnp.asarray(scene.params["radius"]) + 0.013
    grad = np.asarray(jax.grad(total)(r0))
    h = 1e-6
    layer = cfg.grid.shape[2] - 4
    for idx in ((layer, 0), (layer, 1), (layer - 2, 3), (layer + 2, 2)):
        fd = (float(total(r0.at[idx].add(h))) - float(total(r0.at[idx].add(-h)))) / (
            2 * h)
        assert grad[idx] == pytest.approx(fd, rel=1e-6), idx
        assert grad[idx] > 0.1  # more radius, more concrete
    # the bottom layer's radius is read by no cell with concrete (below the toe)
    assert np.all(grad[0] == 0.0) and np.all(grad[2] > 0.0)


@pytest.mark.slow
def test_run_gradient_in_sector_radius_and_layered_soil_matches_fd():
    """jax.grad through the whole run (diffrax, float64) against central
    differences (slow: compiling the run's gradient takes ~30-90 s here)."""
    scene, wire = _wire_fn()
    k0 = jnp.asarray(scene.params["soil_k"])
    dr0 = 0.037
    g_r, g_k = jax.grad(wire, argnums=(0, 1))(dr0, k0)
    h = 1e-5
    fd = (float(wire(dr0 + h, k0)) - float(wire(dr0 - h, k0))) / (2 * h)
    assert float(g_r) == pytest.approx(fd, rel=1e-6) and float(g_r) > 1.0
    v = jnp.asarray([0.6, -0.8])
    fd = (float(wire(dr0, k0 + h * v)) - float(wire(dr0, k0 - h * v))) / (2 * h)
    assert float(jnp.dot(g_k, v)) == pytest.approx(fd, rel=1e-5)
    assert np.all(np.abs(np.asarray(g_k)) > 1e-3)


def _linear(p):
    return 3.0 + 2.0 * p[..., 0] - 1.5 * p[..., 1] + 0.7 * p[..., 2]


def test_interpolation_is_exact_for_linear_fields_and_differentiable():
    full = dshaft.scenes.drilled_shaft(symmetry="full", **SMALL)
    quarter = dshaft.scenes.drilled_shaft(**SMALL)
    rng = np.random.default_rng(3)
    for scene, law in ((full, _linear), (quarter, lambda p: 3.0 + 0.7 * p[..., 2])):
        cfg = scene.config
        g = cfg.grid
        hw, bottom = cfg.dim("half_width"), cfg.dim("bottom")
        pts = np.column_stack([rng.uniform(-hw, hw, 60), rng.uniform(-hw, hw, 60),
                               rng.uniform(bottom, 0.0, 60)])
        pts[:3] = [(hw, hw, 0.0), (-hw, -hw, bottom), (0.0, 0.0, 0.0)]  # corners
        field = np.where(g.node, law(g.positions()), 1e6)  # holes hold junk
        st = probes.stencil(cfg, pts)
        at_sites = st.apply(field.reshape(-1)[st.sites])
        np.testing.assert_allclose(at_sites, law(pts), atol=1e-12)
        np.testing.assert_allclose(probes.sample(cfg, field, pts), law(pts),
                                   atol=1e-12)
        noise = rng.normal(size=g.shape)  # the two forms agree on any field
        np.testing.assert_allclose(st.apply(noise.reshape(-1)[st.sites]),
                                   probes.sample(cfg, noise, pts), atol=1e-13)
    # On a curved surface (a cylinder's, R = 0.3 m, u = 0.07 m): the sites outside
    # take linear extrapolations from the nodes inside.
    cyl = dshaft.scenes.thermal_cylinder(radius=0.3, length=0.3, spacing=0.1,
                                         ends="convective")
    g = cyl.config.grid
    a = np.linspace(0.0, 2 * np.pi, 13)
    rim = np.column_stack([0.3 * np.cos(a), 0.3 * np.sin(a), np.full(13, 0.17)])
    pos = g.positions()
    rise = np.where(g.node, 4.0 - 2.0 * pos[..., 2], 1e6)
    np.testing.assert_allclose(dshaft.thermal.sample(cyl.config, rise, rim),
                               4.0 - 2.0 * 0.17, atol=1e-12)
    square = np.where(g.node, pos[..., 0] ** 2 + pos[..., 1] ** 2, 1e6)
    np.testing.assert_allclose(dshaft.thermal.sample(cyl.config, square, rim), 0.09,
                               rtol=0.08)  # O(u^2)
    # Differentiable in the points (traced under jit), against central differences.
    cfg = full.config
    field = np.where(cfg.grid.node, np.sin(3 * cfg.grid.positions()).sum(-1), 0.0)
    loss = jax.jit(lambda p: jnp.sum(dshaft.thermal.sample(cfg, field, p) ** 2))
    p0 = np.array([[0.31, -0.22, -0.87], [-0.5, 0.13, -1.4]])
    grad = np.asarray(jax.grad(loss)(jnp.asarray(p0)))
    h = 1e-6
    for i in range(2):
        for a in range(3):
            e = np.zeros_like(p0)
            e[i, a] = h
            fd = (float(loss(p0 + e)) - float(loss(p0 - e))) / (2 * h)
            assert grad[i, a] == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_interpolation_converges_at_second_order():
    def smooth(p):
        return np.sin(2 * p[..., 0]) * np.cos(1.5 * p[..., 1]) + p[..., 2] ** 2

    rng = np.random.default_rng(4)
    pts = np.column_stack([rng.uniform(-0.6, 0.6, 200), rng.uniform(-0.6, 0.6, 200),
                           rng.uniform(-1.1, -0.1, 200)])
    errors = []
    for spacing in (0.2, 0.1):
        scene = dshaft.scenes.drilled_shaft(length=1.0, spacing=spacing,
                                            symmetry="full",
                                            soil=Soil(extent=0.4, depth_below_toe=0.4))
        g = scene.config.grid
        field = np.where(g.node, smooth(g.positions()), 0.0)
        value = np.asarray(dshaft.thermal.sample(scene.config, field, pts))
        errors.append(np.abs(value - smooth(pts)).max())
    assert 3.0 < errors[0] / errors[1] < 5.0  # O(u^2)


def test_cage_probes_off_centre_and_at_given_angles():
    scene = dshaft.scenes.drilled_shaft(symmetry="full", **SMALL)
    pts = dshaft.thermal.cage_probes(scene, cover=0.1, every=0.5,
                                     offset=(0.05, -0.02), angles=[0, 60, 200])
    assert pts.shape == (5 * 3, 3)
    wires = pts[:3, :2] - np.array([0.05, -0.02])
    np.testing.assert_allclose(np.hypot(*wires.T), 0.5)
    np.testing.assert_allclose(np.degrees(np.arctan2(wires[:, 1], wires[:, 0])),
                               [0, 60, -160], atol=1e-12)
    np.testing.assert_allclose(pts[::3, 2], -0.5 * np.arange(5))
    default = dshaft.thermal.cage_probes(scene, cables=6)
    assert default.shape[0] % 6 == 0
    with pytest.raises(InputError, match="cables=3 but 2 angles"):
        dshaft.thermal.cage_probes(scene, cables=3, angles=[0, 90])
    with pytest.raises(InputError, match="outside the radius"):
        dshaft.thermal.cage_probes(scene, cover=0.05, offset=(0.2, 0.0))
    with pytest.raises(InputError, match="offset"):
        dshaft.thermal.cage_probes(scene, offset=(0.1,))


def test_layered_dipping_soil():
    layers = [Soil(extent=0.6, depth_below_toe=0.6, conductivity=1.2),
              SoilLayer(top=0.8, conductivity=2.5, heat_capacity=2.4e6, dip=20.0),
              SoilLayer(top=1.6, conductivity=1.8, heat_capacity=1.9e6)]
    scene = dshaft.scenes.drilled_shaft(length=2.0, spacing=0.2, symmetry="full",
                                        soil=layers)
    cfg = scene.config
    np.testing.assert_array_equal(scene.params["soil_k"], [1.2, 2.5, 1.8])
    pos = cfg.grid.positions()
    depth = -pos[..., 2]
    top1 = 0.8 + pos[..., 0] * math.tan(math.radians(20.0))  # dips towards +x
    want = np.where(depth >= 1.6 - 1e-9, 2, np.where(depth >= top1 - 1e-9, 1, 0))
    np.testing.assert_array_equal(cfg.soil_layer, want)
    assert {0, 1, 2} <= set(np.unique(cfg.soil_layer[cfg.grid.node]))
    geom = device_geometry(cfg, jnp.float64)
    fields = prepare_fields(cfg, scene.params, geom)
    phi = np.asarray(fields.phi)
    np.testing.assert_allclose(np.asarray(fields.soil_k),
                               (1 - phi) * np.array([1.2, 2.5, 1.8])[want], rtol=1e-15)
    # Equal layers are one soil (gradients in soil_k: the wire test above).
    same = dshaft.scenes.drilled_shaft(
        symmetry="full", length=2.0, spacing=0.2,
        soil=[SOIL, {"top": 1.0, "conductivity": SOIL.conductivity,
                     "heat_capacity": SOIL.heat_capacity}])
    one = dshaft.scenes.drilled_shaft(symmetry="full", **SMALL)
    f_same = prepare_fields(same.config, same.params, geom)
    f_one = prepare_fields(one.config, one.params, geom)
    np.testing.assert_array_equal(np.asarray(f_same.soil_k), np.asarray(f_one.soil_k))
    np.testing.assert_array_equal(np.asarray(f_same.soil_rho_c),
                                  np.asarray(f_one.soil_rho_c))


def test_bad_input_is_refused():
    shaft = dshaft.scenes.drilled_shaft
    with pytest.raises(InputError, match="strictly ascending"):
        shaft(symmetry="full", sectors=[0, 180, 90], **SMALL)
    with pytest.raises(InputError, match=r"\[0, 360\)"):
        shaft(symmetry="full", sectors=[0, 90, 360], **SMALL)
    with pytest.raises(InputError, match="sectors=0"):
        shaft(symmetry="full", sectors=0, **SMALL)
    with pytest.raises(InputError, match="not symmetric about x = 0"):
        shaft(sectors=[0, 120, 240], **SMALL)
    with pytest.raises(InputError, match="symmetry"):
        shaft(symmetry="half", **SMALL)
    with pytest.raises(InputError, match="dipping"):
        shaft(length=2.0, spacing=0.2, soil=[SOIL, SoilLayer(1.0, 2.0, 2e6, dip=5)])
    with pytest.raises(InputError, match="deeper than"):
        shaft(symmetry="full", length=2.0, spacing=0.2,
              soil=[SOIL, SoilLayer(1.0, 2.0, 2e6), SoilLayer(0.5, 2.0, 2e6)])
    with pytest.raises(InputError, match="SoilLayer.dip"):
        SoilLayer(1.0, 2.0, 2e6, dip=95.0)
    with pytest.raises(InputError, match="band"):
        shaft(band=0.7, **SMALL)
    scene = shaft(symmetry="full", sectors=4, **SMALL)
    nz = scene.config.grid.shape[2]
    with pytest.raises(InputError, match=rf"shape \({nz},\); this scene needs "
                                         rf"\({nz}, 4\)"):
        dshaft.run(scene.with_params(radius=np.full(nz, 0.6)), n_steps=1)
    with pytest.raises(InputError, match="outside the band"):
        dshaft.run(scene.with_params(radius=np.full((nz, 4), 0.9)), n_steps=1)
    quarter = shaft(sectors=4, **SMALL)
    lopsided = np.full((nz, 4), 0.6)
    lopsided[:, 0] = 0.65
    with pytest.raises(InputError, match="mirror images"):
        dshaft.run(quarter.with_params(radius=lopsided), n_steps=1)
    with pytest.raises(InputError, match="outside the domain"):
        dshaft.run(scene, n_steps=1, probes=[(0.0, 0.0, 0.5)])
    with pytest.raises(InputError, match="outside the domain"):
        dshaft.thermal.sample(scene.config, scene.state.temperature,
                              np.array([[5.0, 0.0, -1.0]]))
    with pytest.raises(InputError, match="soil_k"):
        layered = shaft(symmetry="full", length=2.0, spacing=0.2,
                        soil=[SOIL, SoilLayer(1.0, 2.0, 2e6)])
        dshaft.run(layered.with_params(soil_k=1.5), n_steps=1)
