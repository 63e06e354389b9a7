"""Curing stress: the coupled run's cost, its gradient's, and the mix table.

Method. ``runs``: ``dshaft.scenes.curing_shaft`` of a 1.2 m x 10 m shaft in soil
(quarter model, Soil(extent 1.5 m, 1.5 m below the toe), placed at 25 C in 15 C
air), 7 days at 2 h intervals, at 10 cm and 5 cm (``--quick``: 1 day at 15 cm):
wall time, the heat network's share and the mechanics' (the CG solves), CG
iterations per interval, particles and bonds. The 5 cm row runs its first day
only (on this 2-core CPU its 7 days would take hours) and gives the 7 days'
wall time extrapolated from it (``extrapolated``: true). ``gradient``: ``jax.grad`` of the
peak cracking index with respect to the placement temperature and the binder
content (``dshaft.design.design_function``) on a 1.5 m x 0.9 m shaft at 15 cm over
24 h, against its forward run: seconds (compiled, best of 2) and the peak memory
XLA reserves for each program (``memory_analysis``: temporaries + outputs).
``mixes``: a 1.2 m x 6 m shaft at 15 cm for 5 days over four mixes and two
placement temperatures: peak temperature, the largest centre-to-surface
difference, the 20 C rule's verdict, the peak cracking index and whether the
shaft cracks; ``disagree`` marks the rows where the rule and the mechanics differ.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

import dshaft
from dshaft.bench.timing import best_of
from dshaft.design import design_function
from dshaft.thermal import Mix, Soil

DAY = 86400.0
SOIL = dict(extent=1.5, depth_below_toe=1.5, temperature=15.0)
MIXES = {
    "Type I/II, 420 kg": Mix(binder=420.0, w_cm=0.40),
    "Type I/II, 330 kg": Mix(binder=330.0, w_cm=0.45),
    "25 % fly ash, 400 kg": Mix(binder=400.0, w_cm=0.42, fly_ash=0.25),
    "50 % slag, 400 kg": Mix(binder=400.0, w_cm=0.42, slag=0.5),
}


def _shaft(spacing, length=10.0, mix=None, placement=25.0, **kwargs):
    return dshaft.scenes.curing_shaft(length=length, diameter=1.2, spacing=spacing,
                                      mix=mix, soil=Soil(**SOIL), air_temperature=15.0,
                                      placement_temperature=placement, **kwargs)


def run_row(spacing: float, days: float, of_days: float | None = None) -> dict:
    """The coupled run of ``days``; with ``of_days``, the wall time of that many
    days extrapolated from it (the first day's intervals cost no less than later
    ones: set and cracking happen then)."""
    scene = _shaft(spacing)
    t0 = time.perf_counter()
    result = dshaft.run(scene, duration=days * DAY, sample_every=7200.0)
    wall = time.perf_counter() - t0
    s = result.summary
    extra = ({} if of_days is None else
             {"extrapolated": True, f"wall_{of_days:g}_days_s": wall * of_days / days})
    return {**extra, "spacing_m": spacing, "days": days, "particles": s["n_particles"],
            "bonds": s["n_bonds"], "wall_s": wall, "thermal_s": s["thermal_seconds"],
            "mechanics_s": s["mechanics_seconds"],
            "mechanics_share": s["mechanics_seconds"] / wall,
            "cg_iterations_per_interval": s["cg_iterations"] / s["n_intervals"],
            "peak_index": s["peak_cracking_index"]["value"], "cracked": s["cracked"],
            "max_difference_C": s["max_temperature_difference_C"]}


def _memory(compiled) -> float | None:
    try:
        m = compiled.memory_analysis()
        return float(m.temp_size_in_bytes + m.output_size_in_bytes) / 2**20
    except Exception:  # not every backend reports it
        return None


def gradient_row() -> dict:
    scene = dshaft.scenes.curing_shaft(
        length=1.5, diameter=0.9, spacing=0.15, mix=Mix(binder=300.0),
        soil=Soil(extent=0.6, depth_below_toe=0.6, temperature=20.0),
        air_temperature=20.0, placement_temperature=22.0, interface_strength=1e7)
    fn = design_function(scene, duration=DAY, sample_every=4 * 3600.0, dt=120.0)
    x = {"placement_temperature": jnp.asarray(22.0), "binder": jnp.asarray(300.0)}
    forward = jax.jit(lambda v: fn(v).peak_index).lower(x).compile()
    grad = jax.jit(jax.grad(lambda v: fn(v).peak_index)).lower(x).compile()
    t_f = best_of(forward, (x,), repeats=2).seconds
    t_g = best_of(grad, (x,), repeats=2).seconds
    return {"particles": scene.config.n_particles, "intervals": 6,
            "forward_s": t_f, "gradient_s": t_g, "ratio": t_g / t_f,
            "forward_MiB": _memory(forward), "gradient_MiB": _memory(grad)}


def mix_rows(quick: bool) -> list[dict]:
    rows = []
    mixes = list(MIXES.items())[:2] if quick else list(MIXES.items())
    for name, mix in mixes:
        for placement in ((25.0,) if quick else (20.0, 30.0)):
            scene = _shaft(0.15, length=3.0 if quick else 6.0,
                           mix=mix, placement=placement)
            r = dshaft.run(scene, duration=(1 if quick else 5) * DAY,
                           sample_every=7200.0)
            s = r.summary
            rows.append({"mix": name, "placement_C": placement,
                         "peak_temperature_C": s["peak_temperature_C"],
                         "max_difference_C": s["max_temperature_difference_C"],
                         "rule_20C_passed": s["rule_20C_passed"],
                         "peak_index": s["peak_cracking_index"]["value"],
                         "peak_time_h": s["peak_cracking_index"]["time_h"],
                         "cracked": s["cracked"],
                         "first_crack_h": s["first_crack_time_h"],
                         "disagree": not s["rule_and_mechanics_agree"]})
    return rows


def section(quick: bool) -> dict:
    runs = ([run_row(0.15, 1.0)] if quick
            else [run_row(0.1, 7.0), run_row(0.05, 1.0, of_days=7.0)])
    return {"method": __doc__.split("\n\n")[1].replace("\n", " "), "rows": runs,
            "gradient": [gradient_row()], "mixes": mix_rows(quick)}
