"""``load_test``: the axial static load test of a shaft (ASTM D1143's quick test
without its holds): the head loaded in steps, each step relaxed to static
equilibrium (``dshaft.relax``) from the last one, the head's settlement against the
load, and the head stiffness from the first steps.

What is loaded and held. The head load is a constant downward force spread evenly
over the head's concrete nodes (a flexible, uniform pressure; the settlement is the
mean of those nodes' downward displacements). The scene's own supports stand for
the ground under a static load (``model.support()``): a ``shaft_wave`` in soil has
the soil box's outer and bottom faces held (its Lysmer dashpots, which matter only
for waves, are left out of the relaxation); a ``shaft_wave`` without soil stands on
its toe layer, held (a rigid, rough base: end bearing on rock); a ``pile_1d`` is
carried by its soil and toe springs, or, with neither, by its toe node, held. The
hammer plays no part. Self-weight is left out: settlements are read from the
shaft's state before the first step (a load test's zero reading), which is exact
for a linear shaft and, with cracks, assumes the weight does not open or close one.

Cracks. A cracked shaft is the same scene with some bonds broken,
``shaft.with_state(shaft.state._replace(bond_intact=mask))``: a broken bond pushes
when its ends overlap (a closed crack carries compression) and never pulls. Only
the generic bond kernel reads ``bond_intact`` (the sub-lattice stencil takes every
bond as intact), so a shaft with a broken bond is relaxed on it. Bonds do not break
during the test (the model is linear elastic up to its cracks, and does not crush).

Stiffness. The model is the lattice's: a ``shaft_wave``'s section is its
staircase's, ``d^2`` a node of a layer counted by its ``mass_fraction``, which is
4-10 % below ``pi D^2 / 4`` at R/d = 3-12 (its bar speed is right, by
``section_factor``), so its head stiffness is that much below a 1-D model's of the
nominal section (``dshaft validate``'s ``load_test_elastic`` cases). The bonds'
exact kinematics make the response nonlinear at the order of the strain (the
secant stiffness falls by about 1e-4 of itself per 1e-4 of axial strain).

Crushing. The crushing load is ``compressive_strength`` times the smallest concrete
section along the shaft (``model.concrete_area``: the nominal ``pi D^2 / 4`` times
the lowest concrete share of a layer, so a neck lowers it). A load above it raises
``InputError`` unless ``allow_crushing=True``: the linear model would go on
carrying it. The default strength is the concrete's from its modulus by ACI 318-19
eq. 19.2.2.1.b for normal-weight concrete, ``E_c = 4700 sqrt(f'c)`` (MPa), so
``f'c = (E_c / 4700 MPa)^2 MPa``: 40.7 MPa at 30 GPa, 72.4 MPa at 40 GPa.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from dshaft import checks
from dshaft._util import concrete
from dshaft.errors import InputError
from dshaft.mechanics.config import Load, MechConfig, engine_params
from dshaft.mechanics.relaxation import METHODS, relax
from dshaft.mechanics.simulator import make_simulator
from dshaft.scene import Scene

# How many of the first steps the head stiffness is fitted on, by default.
LINEAR_STEPS = 3
# ACI 318-19 eq. 19.2.2.1.b: E_c = ACI_MODULUS_FACTOR sqrt(f'c), both in MPa.
ACI_MODULUS_FACTOR = 4700.0


@dataclasses.dataclass
class LoadTest:
    """The result of ``load_test``.

    loads: (n,) head loads, N (compressive positive). settlements: (n,) the head
    nodes' mean downward displacement at each step's equilibrium, m. stiffness: the
    head stiffness, N/m: the least-squares slope, through the origin, of load
    against settlement over the first ``linear_steps`` steps. iterations,
    residuals, converged: (n,) per step (``dshaft.Relaxed``'s). crushing_load: N,
    ``compressive_strength`` (Pa) x ``section_area`` (m^2, the smallest concrete
    section). kernel: the bond kernel the relaxations ran on. broken_bonds: how
    many bonds the shaft had broken. state: the last step's equilibrium
    (``MechState``) of the relaxed scene, whose nodes are the shaft's.
    """

    loads: np.ndarray
    settlements: np.ndarray
    stiffness: float
    linear_steps: int
    iterations: np.ndarray
    residuals: np.ndarray
    converged: np.ndarray
    crushing_load: float
    compressive_strength: float
    section_area: float
    kernel: str
    broken_bonds: int
    state: object

    @property
    def summary(self) -> dict:
        """Plain numbers: the head stiffness (N/m), the last step's load (N),
        settlement (m) and secant stiffness (N/m), the crushing load (N) and its
        factors, the relaxations' iterations and whether all converged."""
        return {
            "stiffness": float(self.stiffness),
            "linear_steps": int(self.linear_steps),
            "max_load": float(self.loads[-1]),
            "max_settlement": float(self.settlements[-1]),
            "secant_stiffness": float(self.loads[-1] / self.settlements[-1]),
            "crushing_load": float(self.crushing_load),
            "compressive_strength": float(self.compressive_strength),
            "section_area": float(self.section_area),
            "iterations": int(np.sum(self.iterations)),
            "converged": bool(np.all(self.converged)),
            "kernel": self.kernel,
            "broken_bonds": int(self.broken_bonds),
        }


def default_strength(youngs: float) -> float:
    """The compressive strength of normal-weight concrete of modulus ``youngs``
    (Pa), Pa: ACI 318-19 eq. 19.2.2.1.b inverted (module docstring)."""
    return (float(youngs) / 1e6 / ACI_MODULUS_FACTOR) ** 2 * 1e6


def load_test(shaft: Scene, loads=None, *, max_load: float | None = None,
              steps: int = 5, compressive_strength: float | None = None,
              allow_crushing: bool = False, linear_steps: int | None = None,
              method: str = "adaptive", tol: float = 1e-10,
              max_iterations: int = 200_000, dtype=None) -> LoadTest:
    """The static axial load test of ``shaft`` (a ``shaft_wave`` or ``pile_1d``
    scene, intact or with broken bonds; see the module docstring).

    loads: the head loads, N, positive (compressive) and increasing; or
    ``max_load`` (N) in ``steps`` equal increments. compressive_strength: Pa
    (default from the concrete's modulus, ACI 318); a load above the crushing
    load raises ``InputError`` unless ``allow_crushing``. linear_steps: how many
    of the first steps the head stiffness is fitted on (default ``LINEAR_STEPS``,
    or every step when there are fewer). method, tol, max_iterations, dtype: as
    for ``dshaft.relax`` (``tol`` on each step's out-of-balance force ratio).

    A crack on one side of a shaft without soil bends it under an axial load,
    and adaptive DR, its damping tuned to the axial mode, overdamps the bending:
    such a step can take tens of thousands of iterations (``method="local"`` was
    3.5 times faster on one); a shaft in soil, or cracks symmetric about the
    axis, relax as fast as the intact shaft.
    """
    model = _shaft_model(shaft)
    loads = _loads(loads, max_load, steps)
    linear_steps = _linear_steps(linear_steps, len(loads))
    checks.choice("method", method, METHODS)
    strength = _strength(shaft, compressive_strength)
    area = model.concrete_area(shaft.params)
    crushing = strength * area
    _check_crushing(loads, max_load, crushing, strength, area, allow_crushing)
    head = np.asarray(model.head_nodes())
    scene = _static_scene(shaft, model, head)
    intact = np.asarray(shaft.state.bond_intact, bool)
    kernel = "auto" if intact.all() else "generic"
    backend = make_simulator(scene.config, scene.params, kernel).backend.describe()
    settlements, rows, state = _relax_steps(
        scene, loads, head, kernel, dict(method=method, tol=tol, dtype=dtype,
                                         max_iterations=max_iterations))
    first = slice(0, linear_steps)
    stiffness = float(np.dot(loads[first], settlements[first])
                      / np.dot(settlements[first], settlements[first]))
    iterations, residuals, converged = (np.asarray(c) for c in zip(*rows))
    return LoadTest(loads, settlements, stiffness, linear_steps, iterations,
                    residuals, converged.astype(bool), crushing, strength, area,
                    backend, int(np.sum(~intact)), state)


def _relax_steps(scene: Scene, loads, head, kernel: str, options: dict):
    """(settlements (n,) m, [(iterations, residual, converged)], last state): each
    load relaxed from the equilibrium of the one before."""
    state = scene.state
    zero = np.asarray(concrete(state.displacement))[head, 2].mean()
    settlements, rows = [], []
    for load in loads:
        step = dataclasses.replace(scene, params=_with_head_load(
            scene.params, load / head.size)).with_state(state)
        relaxed = relax(step, kernel=kernel, **options)
        state = relaxed.state
        settlements.append(float(zero - np.asarray(state.displacement)[head, 2].mean()))
        rows.append((relaxed.iterations, relaxed.residual, relaxed.converged))
    return np.asarray(settlements), rows, state


def _linear_steps(linear_steps, n_steps: int) -> int:
    if linear_steps is None:
        return min(LINEAR_STEPS, n_steps)
    if (isinstance(linear_steps, bool) or int(linear_steps) != linear_steps
            or not 1 <= linear_steps <= n_steps):
        raise InputError(f"linear_steps={linear_steps!r} must be an integer in "
                         f"[1, {n_steps}] (the number of load steps)")
    return int(linear_steps)


def _strength(shaft: Scene, compressive_strength) -> float:
    if compressive_strength is None:
        return default_strength(concrete(shaft.params["concrete"]["youngs"]))
    checks.scalars(compressive_strength=compressive_strength)
    checks.positive("compressive_strength", compressive_strength, "Pa")
    return float(compressive_strength)


def _shaft_model(shaft):
    config = getattr(shaft, "config", None)
    model = getattr(config, "model", None)
    needed = ("head_nodes", "support", "concrete_area")
    if not (isinstance(shaft, Scene) and isinstance(config, MechConfig)
            and all(hasattr(model, name) for name in needed)):
        got = getattr(config, "builder", type(shaft).__name__)
        raise InputError("load_test needs a shaft scene (dshaft.scenes.shaft_wave or "
                         f"pile_1d); got {got!r}")
    return model


def _loads(loads, max_load, steps) -> np.ndarray:
    """The head loads, N, checked: positive, finite, increasing."""
    if (loads is None) == (max_load is None):
        raise InputError("load_test: give either loads=[...] (N) or max_load= (N) "
                         "with steps=, not both" if loads is not None else
                         "load_test: give loads=[...] (N, the head load of each "
                         "step) or max_load= (N) with steps=")
    if max_load is not None:
        checks.scalars(max_load=max_load)
        checks.positive("max_load", max_load, "N")
        if isinstance(steps, bool) or int(steps) != steps or steps < 1:
            raise InputError(f"steps={steps!r} must be an integer >= 1")
        return float(max_load) * np.arange(1, int(steps) + 1) / int(steps)
    try:
        values = np.asarray(loads, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"loads={loads!r} must be a list of head loads, N") from None
    if values.ndim != 1 or not values.size:
        raise InputError(f"loads={loads!r} must be a non-empty list of head loads, N")
    for k, value in enumerate(values):
        checks.positive(f"loads[{k}]", value, "N (compressive, downwards)")
    steps_down = np.nonzero(np.diff(values) <= 0)[0]
    if steps_down.size:
        k = int(steps_down[0]) + 1
        raise InputError(f"loads[{k}]={float(values[k])!r} N must exceed "
                         f"loads[{k - 1}]={float(values[k - 1])!r} N: a load test's "
                         "steps increase")
    return values


def _check_crushing(loads, max_load, crushing, strength, area, allow) -> None:
    over = np.nonzero(loads > crushing)[0]
    if allow or not over.size:
        return
    k = int(over[0])
    field = "max_load" if max_load is not None else f"loads[{k}]"
    value = float(max_load) if max_load is not None else float(loads[k])
    raise InputError(
        f"{field}={value!r} N exceeds the shaft's crushing load {crushing:.6g} N "
        f"(compressive_strength {strength:.6g} Pa x its smallest concrete section "
        f"{area:.6g} m^2): the linear model would carry it regardless; pass "
        "allow_crushing=True to run it anyway, or a lower load")


def _static_scene(shaft: Scene, model, head: np.ndarray) -> Scene:
    """The shaft as the engine sees it (its model's params evaluated: ``relax``
    reads engine params), held at ``model.support()``, without the hammer, the
    per-node dashpots (static equilibrium does not see them) or gravity, and one
    constant downward load on the head nodes (amplitude set per step)."""
    params = jax.tree_util.tree_map(np.asarray, engine_params(shaft.config,
                                                              shaft.params))
    config = dataclasses.replace(
        shaft.config, model=None, viscous=False, gravity=False,
        fixed=np.asarray(shaft.config.fixed, bool) | model.support(),
        loads=(Load("constant", head, np.array([0.0, 0.0, -1.0])),))
    params["loads"] = [{"amplitude": np.float64(0.0), "duration": np.float64(0.0)}]
    return Scene(config, params, shaft.state)


def _with_head_load(params: dict, per_node: float) -> dict:
    out = dict(params)
    out["loads"] = [{"amplitude": np.float64(per_node), "duration": np.float64(0.0)}]
    return out

