"""The inversion's forward model and misfit: ``inverse.rod`` reproduces
``dshaft.run`` on a ``pile_1d`` scene, the travel-time grid makes the record a
function of ``2 L / c`` only, the toe column reflects as 1-D theory says, and the
misfit's gradient matches central finite differences in float64."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dshaft
from dshaft.scenes.pile_1d import pile_1d
from inverse import fitting, problem, rod, synthetic
from inverse.prior import ShaftPrior

SOIL = (dshaft.SoilLayer(0.0, 7.0, 200.0, 1900.0, 0.3),)


def _shaft(**changes):
    base = {"wave_speed": 4000.0, "length": 6.0, "shaft_stiffness": 1.0,
            "shaft_damping": 1.0, "toe_ratio": 0.05,
            "defects": {"top": jnp.zeros(0), "thickness": jnp.zeros(0),
                        "area_ratio": jnp.zeros(0)}}
    base.update(changes)
    return base


def test_integrate_reproduces_dshaft_run_on_pile_1d():
    scene = pile_1d(length=8.0, diameter=0.6, n_segments=80,
                    defects=[dshaft.Defect("neck", 3.0, 0.5, 0.7)],
                    hammer=dshaft.Hammer(pulse_width=0.6e-3, peak_force=1000.0))
    dt = 2.0e-5
    result = dshaft.run(scene, duration=6e-3, energy=False, dt=dt, sample_every=1)
    p = scene.config.model.engine_params(scene.params)
    n = result.times.size - 1
    load = 1000.0 * rod.half_sine(jnp.arange(n + 1) * dt, 0.6e-3)
    head = rod.integrate(p["mass"], p["kn"], p["ground_stiffness"], p["viscous"],
                         load, dt)
    reference = -np.asarray(result.receivers["velocity"][:, 0, 2])
    assert np.max(np.abs(np.asarray(head) - reference)) < 1e-10 * np.max(np.abs(reference))


def _grid(length=6.0):
    prior = ShaftPrior(length, 0.6, soil=SOIL)
    return rod.make_grid(prior, 0.6e-3, 8e-3)


def _head(grid, shaft):
    return np.asarray(rod.head_velocity(grid, shaft,
                                        rod.half_sine(jnp.asarray(grid.times), 6e-4)))


def test_free_toe_echo_arrives_at_2L_over_c_with_the_column_reflection():
    grid = _grid()
    free = dataclasses.replace(grid, soil=tuple(dict(s, shear_wave_speed=1e-3)
                                                for s in grid.soil))
    t = grid.times
    for ratio in (0.02, 0.5):
        v = _head(free, _shaft(toe_ratio=ratio))
        first = v[t < 6e-4].max()
        arrival = 2 * 6.0 / 4000.0
        window = (t > arrival - 2e-4) & (t < arrival + 8e-4)
        echo = v[window]
        # The free head doubles a returning wave: the echo over the first arrival
        # is twice the toe's reflection (1 - ratio)/(1 + ratio) (1-D theory). The
        # toe's smooth edge (rod.TOE_EDGE, half a segment) reflects this pulse's
        # highest frequencies less: 8 % low at ratio 0.5 (the inversion fits
        # toe_ratio, so the estimate of the toe absorbs it; the echo's time does
        # not move).
        big = echo[np.argmax(np.abs(echo))]
        assert big / first == pytest.approx(2 * (1 - ratio) / (1 + ratio), rel=0.1)


def test_record_depends_on_length_and_speed_only_through_travel_time():
    grid = _grid()
    a = _head(grid, _shaft(wave_speed=3800.0, length=5.7))
    b = _head(grid, _shaft(wave_speed=4200.0, length=5.7 * 4200.0 / 3800.0))
    # The impedance rho c A scales the whole record; the shape is identical.
    scale = np.dot(a, b) / np.dot(b, b)
    assert np.max(np.abs(a - scale * b)) < 1e-9 * np.max(np.abs(a))


@pytest.fixture(scope="module")
def small_fit():
    truth = synthetic.Shaft("grad", 6.0, 0.6, 3900.0, soil=SOIL,
                            defects=(dshaft.Defect("neck", 2.5, 0.5, 0.7),),
                            pulse_width=0.6e-3)
    rec = dataclasses.replace(synthetic.record(truth, seed=3, resolution=0.05),
                              force=None)
    return fitting.Fit([rec], ShaftPrior(6.0, 0.6, soil=SOIL), 1, 2, 5)


def test_misfit_gradient_matches_finite_differences(small_fit):
    fit = small_fit
    objective = problem_objective(fit)
    theta = problem.start(fit.layout, fit.prior, fit.data, 3950.0)
    theta[fit.layout.defect_index(0)] = [fit.layout.top_theta(2.4, 6.0), 0.2, -0.3]
    theta = jnp.asarray(theta)
    grad = np.asarray(jax.grad(objective)(theta))
    for k in range(theta.size):
        h = 1e-5
        e = jnp.zeros_like(theta).at[k].set(h)
        fd = (objective(theta + e) - objective(theta - e)) / (2 * h)
        assert grad[k] == pytest.approx(float(fd), rel=1e-4, abs=1e-6 * abs(float(
            objective(theta)))), k


def problem_objective(fit):
    mask = fit.mask(1)

    def objective(theta):
        r = fit.residual(theta, mask, 0.0)
        return 0.5 * jnp.sum(r**2) + 0.5 * jnp.sum((theta / problem.PRIOR_SD) ** 2)
    return objective
