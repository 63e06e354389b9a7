"""The TIP inversion's pieces: interpolation, colouring, regulariser, volume,
anomaly runs; the model's gradient and coloured Jacobian against finite
differences on a small shaft; a short inversion of a record made at a finer
spacing (``inverse.tip_synthetic``)."""

import numpy as np
import pytest

from inverse.tip_linear import extent, runs
from inverse.tip_model import hat_matrix
from inverse.tip_summary import _angle_weights


def test_hat_matrix_interpolates_linearly_and_holds_beyond_the_ends():
    knots = np.array([0.0, 1.0, 3.0])
    depth = np.array([-0.5, 0.0, 0.5, 2.0, 3.0, 4.0])
    h = hat_matrix(knots, depth)
    np.testing.assert_allclose(h.sum(1), 1.0)
    values = np.array([1.0, 2.0, 6.0])
    np.testing.assert_allclose(h @ values, [1.0, 1.0, 1.5, 4.0, 6.0, 6.0])


def test_angle_weights_are_periodic_linear_and_handle_unsorted_angles():
    angles = np.array([90.0, 0.0, 180.0, 270.0])  # not sorted
    w = _angle_weights(angles, np.array([0.0, 45.0, 315.0, 360.0, 135.0]))
    np.testing.assert_allclose(w.sum(1), 1.0)
    values = np.array([2.0, 1.0, 3.0, 4.0])  # at 90, 0, 180, 270
    np.testing.assert_allclose(w @ values, [1.0, 1.5, 2.5, 1.0, 2.5])


def test_runs_and_extent():
    flags = np.array([0, 1, 1, 0, 0, 1, 0, 1], bool)
    assert runs(flags) == [(1, 2), (5, 5), (7, 7)]
    depth = np.arange(8) * 0.3
    top, thick = extent(depth, 1, 2)
    assert top == pytest.approx(0.15) and thick == pytest.approx(0.6)
    assert extent(depth, 0, 0)[0] == 0.0


# --- the model on a small shaft (3 m, 0.15 m lattice, 6 h) ---------------------

@pytest.mark.parametrize("regulariser", ["tv", "smooth", "edge"])
def test_radius_regularisers_gradient_and_reweighted_curvature(regulariser):
    """Each regulariser's gradient against central differences of its value; its
    curvature is the iteratively reweighted one (``H z`` is the gradient for the
    TV and Cauchy terms, ``H`` the exact Hessian for the quadratic one)."""
    import types

    from inverse import tip
    from inverse.tip_model import Global, Layout

    layout = Layout(np.linspace(0.0, 3.0, 6), 4, (Global("heat_scale", 1.0, 0.1, "log"),))
    obj = tip._Objective(types.SimpleNamespace(layout=layout, radius=0.5),
                         np.zeros(3), 0.1, regulariser, None)
    z = np.random.default_rng(1).normal(size=layout.size)
    value, grad, curv = obj.regularise(z)
    h = 1e-6
    fd = [(obj.regularise(z + h * e)[0] - obj.regularise(z - h * e)[0]) / (2 * h)
          for e in np.eye(layout.size)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    assert np.all(np.linalg.eigvalsh(curv) > -1e-9)
    np.testing.assert_allclose(curv @ z, grad, rtol=1e-9, atol=1e-9 * np.abs(grad).max())


def test_cauchy_prior_charges_a_real_step_less_than_total_variation():
    """A 25 % step in radius at one knot, in every sector: the Cauchy term is
    ``S log(1 + (d / s)^2)``, a quarter of TV's ``S |d| / s`` (to TV_EPS)."""
    import types

    from inverse import tip
    from inverse.tip_model import RADIUS_SD, Layout

    sectors, step = 4, np.log(0.75)
    layout = Layout(np.linspace(0.0, 3.0, 6), sectors, ())
    z = np.zeros((6, sectors))
    z[3:] = step / RADIUS_SD  # the unbounded log-radius; the step's difference
    model = types.SimpleNamespace(layout=layout, radius=0.5)
    cost = {r: tip._Objective(model, np.zeros(3), 0.1, r, None).regularise(z.ravel())[0]
            for r in ("tv", "edge")}
    x = abs(step) / tip.TV_SCALE
    assert cost["edge"] == pytest.approx(sectors * np.log1p(x**2), rel=1e-12)
    assert cost["tv"] == pytest.approx(sectors * x, rel=0.02)
    assert cost["edge"] < 0.3 * cost["tv"]


@pytest.fixture(scope="module")
def small_model():
    from dshaft.thermal import Mix, Soil
    from inverse.tip_model import TipModel, Wires

    wires = Wires(angles=np.array([0.0, 120.0, 240.0]), radius=0.35,
                  depth=np.arange(0.3, 2.8, 0.3), times=np.array([4.0, 6.0]) * 3600.0)
    site = {"placement_temperature": 25.0, "air_temperature": 20.0, "h_conv": 10.0}
    return TipModel(3.0, 0.9, wires, Mix(), Soil(), site, spacing=0.15,
                    knot_spacing=0.6)


def test_coloured_jacobian_matches_central_differences(small_model):
    import jax

    m = small_model
    z = np.random.default_rng(3).normal(size=m.layout.size) * 0.5
    y, jac = m.jacobian_fn()(z)
    forward = jax.jit(lambda x: m.predict(x).reshape(-1))
    np.testing.assert_allclose(y, np.asarray(forward(z)), rtol=1e-12)
    h = 1e-4
    for col in (0, m.layout.n_radius - 1, m.layout.index("cage_dx"),
                m.layout.index("heat_scale"), m.layout.index("soil_conductivity")):
        e = np.zeros_like(z)
        e[col] = h
        fd = (np.asarray(forward(z + e)) - np.asarray(forward(z - e))) / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 1e-6, col  # every unknown moves the readings
        np.testing.assert_allclose(jac[:, col], fd, atol=1e-5 * scale)


def test_radius_and_cage_offset_move_the_wires_as_heat_flow_says(small_model):
    """A bigger shaft reads warmer; a cage moved towards +x puts wire 1 (0 deg)
    nearer the cold soil and wire 2 (120 deg) further from it."""
    import jax

    m = small_model
    forward = jax.jit(m.predict)
    z0 = np.zeros(m.layout.size)
    base = np.asarray(forward(z0))
    bigger = z0.copy()
    bigger[: m.layout.n_radius] = 0.5
    assert np.all(np.asarray(forward(bigger)) > base)
    moved = z0.copy()
    moved[m.layout.index("cage_dx")] = 1.0  # +0.05 m
    diff = np.asarray(forward(moved)) - base
    assert np.all(diff[..., 0] < 0) and np.all(diff[..., 1] > 0)


def _short_neck_inversion(length, top, thickness, change, time_h, iterations):
    import dataclasses

    from inverse import tip_synthetic as ts
    from inverse.prior import ShaftPrior
    from inverse.tip import Cage, invert

    shaft = dataclasses.replace(
        ts.EXAMPLES["tip_neck"], name="short_neck", length=length, diameter=0.9,
        cage_diameter=0.75, anomalies=(ts.Anomaly(top, thickness, change),),
        time_h=time_h)
    record = ts.record(shaft, spacing=0.1, seed=5)
    prior = ts.prior_for(shaft, 5)
    report = invert(record, ShaftPrior(**prior["shaft"]), mix=prior["mix"],
                    soil=prior["soil"], cage=Cage(**prior["cage"]),
                    site=prior["site"], pour_volume=prior["pour_volume"],
                    spacing=0.15, iterations=iterations)
    return shaft, record, report


def _check_neck(shaft, record, report, top, low, high):
    assert report.verdict == "anomaly"
    necks = [a for a in report.anomalies if a["area_change"]["value"] < 0]
    assert len(necks) == 1
    neck = necks[0]
    assert abs(neck["top"]["value"] - top) < 0.3
    assert low < neck["area_change"]["value"] < high
    for q in (neck["top"], neck["thickness"], neck["area_change"]):
        assert q["low"] <= q["value"] <= q["high"]
    prof = report.radius_profile
    assert len(prof["radius"]) == len(record.depth)
    assert all(lo <= r <= hi for lo, r, hi in zip(prof["low"], prof["radius"],
                                                  prof["high"]))
    assert len(report.cover) == shaft.wires
    assert report.linear_rule["verdict"] in ("intact", "anomaly")
    assert report.misfit < 0.3


def test_inversion_finds_a_strong_neck_fast():
    """A 2.4 m x 0.9 m shaft with a 20 % neck read at 12 h, recorded at 0.1 m
    (the inversion runs at 0.15 m), 0.1 C noise, two LM steps: the neck is found
    where it is and the report is complete (the fast variant of the next)."""
    shaft, record, report = _short_neck_inversion(2.4, 1.0, 0.6, -0.20, 12.0, 2)
    _check_neck(shaft, record, report, 1.0, -0.30, -0.10)


@pytest.mark.slow
def test_inversion_finds_a_neck_the_linear_rule_reads_and_reports_intervals():
    """A 4 m x 0.9 m shaft with a 15 % neck read at 24 h: found, its area change
    near the truth, the report complete."""
    shaft, record, report = _short_neck_inversion(4.0, 1.8, 0.7, -0.15, 24.0, 4)
    _check_neck(shaft, record, report, 1.8, -0.22, -0.09)
