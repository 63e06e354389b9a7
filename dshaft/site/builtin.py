"""The core's site-job kinds: ``forward`` (a scene file, as ``dshaft run`` runs it)
and ``curing`` (the shaft's curing heat).

``curing`` runs ``dshaft.scenes.drilled_shaft`` from the shaft's geometry, mix,
ground and pour for ``duration_h`` and reports the thermal summary (peak
temperature, largest centre-to-surface difference) with the 70 C and 20 C rules'
verdict. It is one small function on purpose: it moves to the coupled curing
stress scene when that lands.
"""

from __future__ import annotations

from pathlib import Path

import dshaft
from dshaft import checks, thermal
from dshaft.errors import InputError
from dshaft.scenes import BUILDERS
from dshaft.scenes.files import read_scene_file
from dshaft.site.jobs import JobKind, Option, always_3d

# Builders whose scenes are no lattice (a chain, a stack, a rod): no GPU wanted.
ONE_D_BUILDERS = ("ball_chain", "ball_stack", "binary_collision", "pile_1d")
HOUR = 3600.0


def _builder(path) -> str:
    doc = checks.read_toml(path, f"scene file {str(path)!r}")
    builder = doc.get("scene", {}).get("builder") if isinstance(doc.get("scene"),
                                                                 dict) else None
    if builder not in BUILDERS:
        raise InputError(f"scene file {str(path)!r} needs [scene] builder = one of "
                         f"{', '.join(BUILDERS)} (it has {builder!r})")
    return builder


def _check_forward(shaft, job) -> None:
    _builder(job.options["scene"])


def _forward_3d(shaft, job) -> bool:
    return _builder(job.options["scene"]) not in ONE_D_BUILDERS


def run_forward(shaft, job, out_dir: Path) -> dict:
    """The job's scene file run as ``dshaft run`` runs it (float64), the result
    saved to ``run.h5`` in the job's folder; ``result.summary`` with the step and
    the samples' span."""
    scene, run_kwargs = read_scene_file(job.options["scene"])
    output = out_dir / "run.h5" if job.options["save"] else None
    result = dshaft.run(scene, output=output, dtype="float64", **run_kwargs)
    times = result.times
    return {**result.summary, "dt": float(result.dt),
            "end_time": float(times[-1]) if len(times) else 0.0,
            "files": ["run.h5"] if output is not None else [],
            "headline": f"{len(times)} samples to {float(times[-1]):.4g} s, "
                        f"dt {float(result.dt):.3g} s"}


def _check_curing(shaft, job) -> None:
    for name in ("duration_h", "sample_every_h", "spacing"):
        if job.options[name] is not None:
            checks.positive(name, job.options[name], "h" if name != "spacing" else "m")


def run_curing(shaft, job, out_dir: Path) -> dict:
    """Curing heat of the shaft for ``duration_h``: the thermal summary and the
    verdict of the 70 C peak and 20 C centre-to-surface rules."""
    options = job.options
    spacing = options["spacing"] or min(0.1, shaft.diameter / 8.0)
    scene = dshaft.scenes.drilled_shaft(
        length=shaft.length, diameter=shaft.diameter, spacing=spacing,
        mix=shaft.mix or thermal.Mix(), soil=shaft.ground or thermal.Soil(),
        symmetry=options["symmetry"], **shaft.pour)
    result = dshaft.run(scene, duration=options["duration_h"] * HOUR,
                        sample_every=options["sample_every_h"] * HOUR,
                        dtype="float64")
    summary = dict(result.summary)
    ok = not summary.get("exceeds_20C", False) and not summary["exceeds_70C"]
    headline = (f"peak {summary['peak_temperature']:.1f} C at "
                f"{summary['peak_time'] / HOUR:.0f} h")
    if "max_difference" in summary:
        headline += f", centre-surface {summary['max_difference']:.1f} C"
    return {**summary, "verdict": "pass" if ok else "fail", "spacing": spacing,
            "duration_h": options["duration_h"],
            "headline": f"{headline}: {'meets' if ok else 'breaks'} the 70 C / 20 C "
                        "rules"}


KINDS = (
    JobKind("forward", run_forward, options=(
        Option("scene", "path", required=True,
               help="a scene TOML file, as dshaft run takes"),
        Option("save", "bool", True, help="write run.h5 in the job's folder")),
        three_d=_forward_3d, check=_check_forward,
        help="a forward run of a scene file"),
    JobKind("curing", run_curing, options=(
        Option("duration_h", "float", 72.0, help="hours after the pour, h"),
        Option("spacing", "float", None,
               help="lattice spacing, m (default min(0.1, D/8))"),
        Option("sample_every_h", "float", 1.0, help="sampling interval, h"),
        Option("symmetry", "str", "quarter", choices=("quarter", "full"),
               help="quarter or full section")),
        three_d=always_3d, check=_check_curing,
        help="curing heat: peak temperature and the 20 C rule"),
)
