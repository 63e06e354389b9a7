"""Section 5, scene specialisation: the step time of a block with one piece of
physics switched on per row, on the path ``make_simulator`` picks for it (the
second row asks for the generic kernel), and the thermal network's own step.

Physics a scene does not use is not in its compiled step, so each row costs only
what it switches on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import jax.numpy as jnp

from dshaft import scenes
from dshaft.bench import thermal
from dshaft.bench.timing import best_of
from dshaft.bench.workloads import DT, SPACING, STIFFNESS, forward, with_random_velocity
from dshaft.mechanics.simulator import expected_path
from dshaft.scene import Scene


def spec_scenes(cells: tuple[int, int, int]) -> Iterator[tuple[str, Scene, str]]:
    """(row name, scene, kernel) per row."""
    base = dict(cells=cells, spacing=SPACING, kn=STIFFNESS, fixed="none")
    yield "bonded, nothing else (stencil)", scenes.fcc_block(**base), "auto"
    yield "bonded, nothing else (generic)", scenes.fcc_block(**base), "generic"
    yield "+ shear springs and rotation", scenes.fcc_block(**base, ks=3e5), "auto"
    yield "+ friction (with shear, rotation)", scenes.fcc_block(
        **base, ks=3e5, friction=0.5), "auto"
    yield "+ breakage", scenes.fcc_block(**base, eps_max=1e-3), "auto"
    plain = scenes.fcc_block(**base)
    cfg = dataclasses.replace(plain.config, contact="linear")
    yield "+ unbonded linear contacts", Scene(cfg, plain.params, plain.state), "auto"


def _row(name: str, scene: Scene, kernel: str, steps: int, repeats: int) -> dict:
    with expected_path():  # off the fast path on purpose: the row names its path
        fwd = forward(with_random_velocity(scene), jnp.float32, steps, kernel, DT)
    sec = best_of(fwd.compiled, fwd.args, repeats).seconds
    return {"scene": name, "path": fwd.backend.describe(), "step_ms": 1e3 * sec / steps}


def _thermal_row(quick: bool) -> dict:
    try:
        return {"scene": "+ thermal", **thermal.coupled_step_benchmark(quick)}
    except Exception as exc:  # the thermal row must not hide the mechanics rows
        return {"scene": "+ thermal", "note": f"failed: {type(exc).__name__}: {exc}"}


def section(quick: bool) -> dict:
    """Section 5's result: method and rows."""
    cells = (5, 5, 5) if quick else (10, 10, 10)
    steps = 100 if quick else 500
    rows = []
    for name, scene, kernel in spec_scenes(cells):
        try:
            rows.append(_row(name, scene, kernel, steps, 1 if quick else 2))
        except Exception as exc:
            note = f"failed: {type(exc).__name__}: {exc}"[:160]
            rows.append({"scene": name, "note": note})
    base = next((r["step_ms"] for r in rows if "step_ms" in r), None)
    for r in rows:
        if "step_ms" in r:
            r["relative"] = r["step_ms"] / base
    rows.append(_thermal_row(quick))
    n = 4 * cells[0] * cells[1] * cells[2]
    return {
        "method": (
            f"FCC block of {n} particles, float32, {steps} steps in a jitted loop, "
            "one piece of physics switched on per row (path = make_simulator's "
            "backend); relative = step time / the first row's; '+ thermal': the "
            "thermal network's own step (float64)"
        ),
        "rows": rows,
    }
