"""Tests of calibration/: the fit step (optim), wave-speed estimator, single and
batched fits, restitution, CLI and registration.

Small specimens (pulse widths 8-24 d) keep the module fast; tolerances leave room
for the estimator's dispersion bias, about <(k h)^2>/8 (wave_speed docstring).
"""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from calibration import (
    fit_restitution,
    fit_wave_speeds,
    fit_wave_speeds_batch,
    measure_wave_speed,
    optim,
    targets_from_material,
)
from calibration import wave_speed as ws
from dshaft import params as schema
from dshaft import scenes
from dshaft.errors import InputError
from dshaft.mechanics import terms

warnings.filterwarnings("ignore", category=FutureWarning)

D, RHO, KN = 0.05, 2400.0, 1e7
MASS = RHO * D**3 / math.sqrt(2.0)


def block(orientation="100", ks=0.0, rotations=False):
    return scenes.fcc_block(cells=(1, 1, 2), spacing=D, density=RHO, kn=KN, ks=ks,
                            fixed="none", orientation=orientation, rotations=rotations)


def p_formula(orientation, kn, ks, m=MASS):
    """PHYSICS.md 2, P-waves of an FCC lattice with normal and shear springs."""
    factor = {"100": (1.0, 1.0), "110": (5 / 4, 3 / 4), "111": (4 / 3, 2 / 3)}
    a, b = factor[orientation]
    return D * math.sqrt((a * kn + b * ks) / m)


def test_targets_match_continuum_formulas():
    t = targets_from_material(youngs=30e9, poisson=0.2, density=2400.0)
    lam = 30e9 * 0.2 / (1.2 * 0.6)
    mu = 30e9 / 2.4
    assert t.cp == pytest.approx(math.sqrt((lam + 2 * mu) / 2400.0), rel=1e-12)
    assert t.cs == pytest.approx(math.sqrt(mu / 2400.0), rel=1e-12)
    assert t.bar == pytest.approx(math.sqrt(30e9 / 2400.0), rel=1e-12)


@pytest.mark.parametrize("kwargs", [
    {"youngs": 30e9, "poisson": 0.5, "density": 2400.0},
    {"youngs": 30e9, "poisson": -1.0, "density": 2400.0},
    {"youngs": 0.0, "poisson": 0.2, "density": 2400.0},
    {"youngs": 30e9, "poisson": 0.2, "density": -1.0},
])
def test_bad_material_raises(kwargs):
    with pytest.raises(InputError):
        targets_from_material(**kwargs)


def test_bad_fit_inputs_raise():
    with pytest.raises(InputError, match="spacing"):
        fit_wave_speeds(4000.0, 2400.0, spacing=0.0)
    with pytest.raises(InputError, match="target"):
        fit_restitution(0.0, contact="linear", kn=1e5)
    with pytest.raises(InputError, match="target"):
        fit_restitution(1.2, contact="linear", kn=1e5)


def test_gn_step_solves_a_linear_least_squares_problem():
    jac = jnp.array([[2.0, 1.0], [1.0, 3.0], [0.5, -1.0]])
    x_true = jnp.array([0.3, -0.2])
    theta = jnp.zeros(2)
    opt = optim.make_optimizer("gauss-newton")
    step = optim.gn_step(opt, opt.init(theta), theta, jac, jac @ (theta - x_true),
                         optim.unbounded(2))
    np.testing.assert_allclose(step.theta, x_true, rtol=1e-6)
    assert not np.any(step.pinned)


def test_gn_step_trust_region_and_bounds():
    opt = optim.make_optimizer("gauss-newton", max_log_step=0.5)
    bounds = optim.stiffness_bounds(True)
    low = optim.LOG_RATIO_BOUNDS[0]
    jac = jnp.eye(2)
    # Far from the solution: each coordinate moves by the trust region only.
    theta = jnp.array([0.0, 0.0])
    step = optim.gn_step(opt, opt.init(theta), theta, jac, jnp.array([-3.0, 3.0]),
                         bounds)
    np.testing.assert_allclose(step.theta, [0.5, -0.5])
    # On the lower ratio bound with the solution outside: frozen there, flagged.
    theta = jnp.array([0.0, low])
    step = optim.gn_step(opt, opt.init(theta), theta, jac, jnp.array([0.1, 1.0]),
                         bounds)
    assert list(np.asarray(step.pinned)) == [0, -1]
    np.testing.assert_allclose(step.theta, [-0.1, low])
    # On the bound with the solution inside: it leaves the bound.
    step = optim.gn_step(opt, opt.init(theta), theta, jac, jnp.array([0.1, -0.2]),
                         bounds)
    assert not np.any(step.pinned) and float(step.theta[1]) == pytest.approx(low + 0.2)


def test_convergence_is_the_relative_speed_error():
    r = jnp.log(jnp.array([1.0009, 0.9991]))
    assert bool(optim.converged(r, 1e-3)) and not bool(optim.converged(r, 8e-4))
    np.testing.assert_allclose(optim.relative_error(r), [9e-4, 9e-4], rtol=1e-9)


def test_specimen_params_follow_the_schema():
    scene = block("111", 0.4 * KN, True)
    params = ws.specimen_params(scene.params, jnp.float32)
    assert set(params) == set(schema.schema(terms.KIND)) | {"loads"}
    assert params["loads"] == []
    assert float(params["kn"]) == KN and params["kn"].dtype == jnp.float32
    assert float(params["gravity"]) == 0.0  # not a lattice parameter: the default
    with pytest.raises(InputError, match="uniform lattice"):
        ws.specimen_params({**scene.params, "kn": np.full(3, KN)}, jnp.float64)


@pytest.mark.parametrize("orientation", ["100", "110", "111"])
@pytest.mark.parametrize("ks, rotations", [(0.0, False), (0.4 * KN, True)])
def test_p_wave_speed_matches_lattice_formula(orientation, ks, rotations):
    c = float(measure_wave_speed(block(orientation, ks, rotations), direction="z",
                                 mode="p"))
    assert c == pytest.approx(p_formula(orientation, KN, ks), rel=5e-3)


def test_direction_selects_crystal_axis(precision):
    c = measure_wave_speed(block("100"), direction="110", dtype=precision)
    assert c.dtype == np.dtype(precision)
    assert float(c) == pytest.approx(p_formula("110", KN, 0.0), rel=5e-3)


def test_s_wave_speed_100_without_rotations():
    ks = 0.5 * KN
    c = float(measure_wave_speed(block("100", ks, False), mode="s"))
    assert c == pytest.approx(D * math.sqrt((KN + 3 * ks) / (2 * MASS)), rel=5e-3)


def test_gradient_matches_central_differences():
    scene = block("111", 0.4 * KN, True)
    first = ws.measure_speed(scene, width=8.0)
    assert first.simulations in (1, 2) and first.dt > 0
    fixed = {"width": 8.0, "dt": first.dt, "speed_hint": first.speed_hint}

    def speed(log_k):
        s = scene.with_params(kn=jnp.exp(log_k[0]), ks=jnp.exp(log_k[1]))
        return measure_wave_speed(s, **fixed)

    x = jnp.log(jnp.array([KN, 0.4 * KN]))
    grad = np.asarray(jax.grad(speed)(x))
    h = 1e-5
    fd = [(float(speed(x.at[i].add(h))) - float(speed(x.at[i].add(-h)))) / (2 * h)
          for i in range(2)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    # Exact scaling c ~ sqrt(stiffness): d log c / d log kn + d log c / d log ks = 1/2.
    assert grad.sum() / float(speed(x)) == pytest.approx(0.5, rel=2e-3)


def test_fitted_kn_central_spring_matches_formula():
    fit = fit_wave_speeds(4000.0, None, spacing=D, density=RHO, orientation="100",
                          tol=1e-5)
    assert fit.converged and fit.feasible
    assert fit.kn == pytest.approx(fit.mass * (4000.0 / D) ** 2, rel=5e-3)
    assert fit.simulations >= fit.iterations
    assert len(fit.history) == fit.iterations


def test_fit_p_and_s_along_111():
    t = targets_from_material(30e9, 0.2, 2400.0)
    fit = fit_wave_speeds(t.cp, t.cs, spacing=D, density=RHO, orientation="111",
                          rotations=False, tol=1e-3, width=8.0)
    assert fit.feasible and fit.converged
    assert fit.rel_error_cp <= 1e-3 and fit.rel_error_cs <= 1e-3
    assert fit.history[0]["max_rel_error"] > 1e-2  # it had to move


def test_fit_along_100_is_infeasible_for_concrete():
    t = targets_from_material(30e9, 0.2, 2400.0)
    fit = fit_wave_speeds(t.cp, t.cs, spacing=D, density=RHO, orientation="100",
                          rotations=False, tol=1e-3, width=8.0)
    assert not fit.feasible
    assert "[100]" in fit.reason and "c_s/c_p" in fit.reason
    assert fit.ks / fit.kn <= 1.01e-4
    # The closest fit splits the misfit: c_s/c_p stays near 1/sqrt(2).
    assert fit.cs / fit.cp == pytest.approx(1 / math.sqrt(2), rel=5e-3)


BATCH_MATERIALS = [targets_from_material(30e9, 0.2, 2400.0),
                   targets_from_material(80e6, 0.3, 2000.0)]  # concrete, dense sand


@pytest.fixture(scope="module")
def batch():
    mats = BATCH_MATERIALS
    return fit_wave_speeds_batch([m.cp for m in mats], [m.cs for m in mats],
                                 [m.density for m in mats], orientation="111",
                                 rotations=False, iterations=5, width=8.0)


def test_batch_fit_in_one_call(batch):
    assert len(batch.fits) == 2 and batch.simulations == 2 * 2 * 5
    for fit, target in zip(batch.fits, BATCH_MATERIALS):
        assert fit.converged and fit.feasible and fit.reason == ""
        assert fit.rel_error_cp <= 1e-3 and fit.rel_error_cs <= 1e-3
        assert fit.density == target.density
        # The reported fit is the first iterate within tol; later ones stand still.
        assert fit.history[fit.iterations - 1]["max_rel_error"] <= 1e-3
        assert all(h["max_rel_error"] > 1e-3 for h in fit.history[:fit.iterations - 1])
        assert fit.history[-1]["kn"] == fit.kn and fit.history[-1]["ks"] == fit.ks


def test_single_and_batched_fits_take_the_same_steps(batch):
    """Same start, step, trust region, bounds and tolerance: the single fit goes
    where the batched one goes; they differ only in each simulation's time step
    (about 1e-3 in the measured speeds). The sand's first ks/kn step is longer
    than 1 in log space, so another trust region (the batch used to clip at 1)
    would put the second iterate's ks 40 % away."""
    t = BATCH_MATERIALS[1]
    single = fit_wave_speeds(t.cp, t.cs, spacing=D, density=t.density,
                             orientation="111", rotations=False, width=8.0)
    member = batch.fits[1]
    start, second = member.history[0], member.history[1]
    assert single.history[0]["kn"] == pytest.approx(start["kn"], rel=1e-12)
    assert single.history[0]["ks"] == pytest.approx(start["ks"], rel=1e-12)
    ratio_step = math.log(second["ks"] / second["kn"] / (start["ks"] / start["kn"]))
    assert 1.0 < abs(ratio_step) < optim.MAX_LOG_STEP
    assert single.history[1]["kn"] == pytest.approx(second["kn"], rel=5e-3)
    assert single.history[1]["ks"] == pytest.approx(second["ks"], rel=5e-3)
    assert single.converged and member.converged
    assert abs(single.iterations - member.iterations) <= 1
    assert single.kn == pytest.approx(member.kn, rel=5e-3)
    assert single.ks == pytest.approx(member.ks, rel=3e-2)


def test_restitution_linear_matches_closed_form():
    fit = fit_restitution(0.3, contact="linear", kn=1e5, radius=0.01, density=2500.0,
                          steps_per_contact=1000, sweep=(0.5, 2.0))
    assert fit.converged
    assert fit.rel_error <= 5e-3
    assert fit.rel_error_closed_form <= 1e-3  # zeta against (5.28)
    assert fit.contact_time == pytest.approx(fit.closed_form_contact_time, rel=2e-3)
    for row in fit.velocity_sweep:  # linear: e does not depend on the impact speed
        assert row["restitution"] == pytest.approx(fit.restitution, rel=1e-6)


def test_restitution_hertz_reaches_target_and_reports_sweep():
    fit = fit_restitution(0.5, contact="hertz", steps_per_contact=400, sweep=(0.5, 2.0))
    assert fit.converged and fit.rel_error <= 5e-3
    assert [row["velocity"] for row in fit.velocity_sweep] == [0.5, 2.0]
    # Hertz contact time falls with impact speed (t_c ~ v^-1/5).
    assert fit.velocity_sweep[0]["contact_time"] > fit.velocity_sweep[1]["contact_time"]


@pytest.mark.parametrize("argv", [
    ["stiffness", "--youngs", "30e9", "--poisson", "0.6", "--density", "2400",
     "--spacing", "0.05"],
    ["stiffness", "--youngs", "-3", "--poisson", "0.2", "--density", "2400",
     "--spacing", "0.05"],
    ["stiffness", "--youngs", "30e9", "--poisson", "0.2", "--density", "2400",
     "--spacing", "0"],
    ["restitution", "--e", "1.5", "--contact", "linear", "--kn", "1e5"],
    ["restitution", "--e", "0", "--contact", "linear", "--kn", "1e5"],
    ["frobnicate"],
])
def test_cli_bad_input_exits_2(argv, capsys):
    from dshaft.cli import main

    assert main(["calibrate"] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("dshaft: error:") and err.count("\n") == 1


def test_cli_list_json(tmp_path, capsys):
    import json

    from dshaft.cli import main

    assert main(["calibrate", "list", "--db", str(tmp_path / "c.sqlite"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == []


def test_command_and_bench_section_are_registered():
    import importlib.metadata

    from calibration import bench, cli

    commands = {ep.name: ep for ep in importlib.metadata.entry_points(
        group="dshaft.commands")}
    assert commands["calibrate"].load() is cli.COMMAND
    assert cli.COMMAND.name == "calibrate" and cli.COMMAND.main is cli.main
    sections = [s for ep in importlib.metadata.entry_points(group="dshaft.bench")
                for s in ep.load()]
    assert bench.SECTIONS[0] in sections
    assert bench.SECTIONS[0].run is bench.calibration_benchmarks


def test_validation_producers_have_the_issue_names():
    from calibration.validation import PRODUCERS

    names = [n for p in PRODUCERS for n in p.names]
    assert "calibration_p_wave" in names and "calibration_restitution_linear" in names


@pytest.mark.slow
def test_independent_time_of_flight_check():
    from calibration.validation import independent_case

    cases = independent_case(fast=False, plots=None, dtype="float64")
    assert len(cases) == 3 and all(c.passed for c in cases), cases
