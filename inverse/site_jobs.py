"""The inversions as site-batch jobs (``dshaft batch``): ``sonic_echo`` and ``tip``.

Registered with the core through the entry-point group ``dshaft.site_jobs`` as
``KINDS`` (``dshaft.site.jobs.JobKind``). Each reads the shaft's records of its
group (``records.sonic_echo``, ``records.tip``), inverts them jointly as
``dshaft invert sonic-echo`` / ``dshaft invert tip`` would, saves the report to
``report.h5`` in the job's folder, and returns the report's ``to_json()`` (less
its wall time, which the batch records beside it) with the summary page's
``headline``, ``profiles`` and ``bands``. The records are read when the site file
is, so a bad one stops the batch before anything runs.
"""

from __future__ import annotations

from pathlib import Path

from dshaft import checks
from dshaft.errors import InputError
from dshaft.site.jobs import JobKind, Option, always_3d, series
from inverse.prior import ShaftPrior
from inverse.records import load_record
from inverse.sonic_echo import MODELS, invert


def _prior(shaft, options) -> ShaftPrior:
    def pair(name):
        value = options.get(name)
        return None if value is None else tuple(value)

    return ShaftPrior(length=shaft.length, diameter=shaft.diameter,
                      wave_speed=shaft.wave_speed, density=shaft.density,
                      toe=shaft.toe, soil=shaft.soil or None,
                      wave_speed_range=pair("wave_speed_range"),
                      length_range=pair("length_range"))


def _sonic_records(shaft, options) -> list:
    return [load_record(path, columns=options["columns"],
                        sensor_radius=options["sensor_radius"])
            for path in shaft.records["sonic_echo"]]


def _check_sonic_echo(shaft, job) -> None:
    options = job.options
    _prior(shaft, options)
    if not 0 <= options["max_defects"] <= 5:
        raise InputError(f"max_defects={options['max_defects']} must lie in 0..5")
    for name in ("starts", "iterations"):
        checks.positive(name, options[name])
    _sonic_records(shaft, options)


def _sonic_echo_3d(shaft, job) -> bool:
    return job.options["model"] == "3d"


def run_sonic_echo(shaft, job, out_dir: Path) -> dict:
    """``inverse.sonic_echo.invert`` of the shaft's sonic-echo records."""
    options = job.options
    report = invert(_sonic_records(shaft, options), shaft=_prior(shaft, options),
                    model=options["model"], max_defects=options["max_defects"],
                    starts=options["starts"], iterations=options["iterations"],
                    sensor_radius=options["sensor_radius"], seed=options["seed"],
                    profile=options["profile"])
    profile = report.profile
    bands = [_band(f"{d['kind']} {d['area_ratio']['value']:.2f}", d)
             for d in report.defects]
    return _result(report, options["save"], out_dir, bands, series(
        profile["depth"], profile["value"], profile["low"], profile["high"],
        "sonic echo: impedance / nominal"))


def _band(label: str, found: dict) -> dict:
    """A summary-page band from a defect or an anomaly (intervals of top and
    thickness, m)."""
    top = found["top"]["value"]
    return {"label": label, "top": top, "bottom": top + found["thickness"]["value"]}


def _result(report, save: bool, out_dir: Path, bands: list, profile: dict) -> dict:
    """The job's result: the report's JSON less its wall time, with the summary
    page's keys; the report saved to ``report.h5`` when ``save``."""
    if save:
        report.save(out_dir / "report.h5")
    out = report.to_json()
    del out["seconds"]
    return {**out, "files": ["report.h5"] if save else [],
            "headline": f"{report.verdict}: {report.summary}", "bands": bands,
            "profiles": [profile]}


def _cage(shaft, options):
    from inverse.tip import Cage

    if shaft.cage_diameter is None:
        raise InputError("a tip job needs the shaft's cage_diameter (m)")
    if not shaft.cage_diameter < shaft.diameter:
        raise InputError(f"cage_diameter={shaft.cage_diameter} must be < diameter="
                         f"{shaft.diameter} (m): the cage sits inside")
    angles = options["wire_angles"]
    return Cage(diameter=shaft.cage_diameter,
                angles=None if angles is None else tuple(angles))


def _tip_records(shaft, options) -> list:
    from inverse.tip_records import load_tip

    return [load_tip(path, noise=options["noise"]) for path in shaft.records["tip"]]


def _check_tip(shaft, job) -> None:
    _cage(shaft, job.options)
    records = _tip_records(shaft, job.options)
    angles = job.options["wire_angles"]
    if angles is not None and len(angles) != len(records[0].wires):
        raise InputError(f"wire_angles gives {len(angles)} angles; "
                         f"{records[0].source} has {len(records[0].wires)} wires")


def run_tip(shaft, job, out_dir: Path) -> dict:
    """``inverse.tip.invert`` of the shaft's thermal-wire records with its mix,
    ground and pour as the priors."""
    from inverse.tip import invert as tip_invert

    options = job.options
    records = _tip_records(shaft, options)
    report = tip_invert(records if len(records) > 1 else records[0],
                        shaft=ShaftPrior(length=shaft.length, diameter=shaft.diameter),
                        mix=shaft.mix, soil=shaft.ground, site=shaft.pour or None,
                        cage=_cage(shaft, options), pour_volume=options["pour_volume"],
                        time_h=options["time_h"], spacing=options["spacing"],
                        iterations=options["iterations"])
    nominal = shaft.diameter / 2.0
    radius = report.radius_profile

    def ratio(key):
        return [(r / nominal) ** 2 if r is not None else None for r in radius[key]]

    bands = [_band(f"anomaly {a['area_change']['value']:+.0%}", a)
             for a in report.anomalies]
    return _result(report, options["save"], out_dir, bands, series(
        radius["depth"], ratio("radius"), ratio("low"), ratio("high"),
        "TIP: section / nominal"))


KINDS = (
    JobKind("sonic_echo", run_sonic_echo, records="sonic_echo", options=(
        Option("max_defects", "int", 3, help="largest number of defects tried, 0..5"),
        Option("starts", "int", 6, help="parallel starts per stage"),
        Option("iterations", "int", 40, help="L-BFGS steps per stage"),
        Option("model", "str", "1d", choices=MODELS, help="1d rod or 3d lattice"),
        Option("profile", "str", None, choices=("tv", "smooth"),
               help="also fit an impedance profile"),
        Option("wave_speed_range", "floats", None, help="[low, high] m/s"),
        Option("length_range", "floats", None, help="[low, high] m"),
        Option("columns", "str", "blows", choices=("blows", "sensors"),
               help="numbered velocity columns are blows or sensors"),
        Option("sensor_radius", "floats", None, help="sensor radii, m (3d)"),
        Option("seed", "int", 0, help="seed of the posterior draws"),
        Option("save", "bool", True, help="write report.h5 in the job's folder")),
        three_d=_sonic_echo_3d, check=_check_sonic_echo,
        help="sonic-echo inversion of the shaft's head records"),
    JobKind("tip", run_tip, records="tip", options=(
        Option("wire_angles", "floats", None,
               help="degrees per wire, in the record's order"),
        Option("pour_volume", "float", None, help="concrete poured, m^3"),
        Option("time_h", "float", None,
               help="hours since the pour, for a record without time_h"),
        Option("spacing", "float", None, help="the model's lattice spacing, m"),
        Option("noise", "float", None, help="reading noise, C"),
        Option("iterations", "int", 6, help="Levenberg-Marquardt steps"),
        Option("save", "bool", True, help="write report.h5 in the job's folder")),
        three_d=always_3d, check=_check_tip,
        help="thermal integrity profiling of the shaft's wire records"),
)
