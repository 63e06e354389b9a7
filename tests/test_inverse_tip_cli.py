"""``dshaft invert tip`` (``inverse.cli``), ``TipReport`` (``inverse.report``) and its
figures (``inverse.tip_plots``).

The plumbing tests (``test_plumbing_*``) replace ``inverse.tip.invert`` with a
function that checks what the CLI passed it and returns a small hand-built
``TipReport``: they test the command's arguments, output, files and figures, not
the inversion. Bad input fails before any inversion: one line, status 2, no
traceback. One slow test runs the real inversion on a short coarse record.
"""

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import inverse.tip
from dshaft import cli
from dshaft.thermal import Mix, Soil
from inverse import TipReport
from inverse.cli import read_mix_file
from inverse.report import TIP_VERDICTS, load_report

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SHAFT = ["--length", "10", "--diameter", "1.2", "--cage-diameter", "0.9"]
CONTRACT_KEYS = {"verdict", "anomalies", "radius_profile", "cover", "cage_offset",
                 "linear_rule", "seconds", "summary", "parameters", "misfit", "notes"}
DEPTH = np.round(np.arange(0.3, 9.91, 0.3), 6)
ANGLES = (0.0, 90.0, 180.0, 270.0)


def _iv(value, low=None, high=None) -> dict:
    return {"value": value, "low": value if low is None else low,
            "high": value if high is None else high}


def hand_report(times=(86400.0,)) -> TipReport:
    """A small TipReport: 4 wires, a 10 % neck at 5.1-5.7 m on the 90 deg
    sector, a 30 mm cage offset along y, one NaN reading and one NaN in the rule's
    cover (it gives none for that wire)."""
    n, s = DEPTH.size, len(ANGLES)
    neck = (DEPTH >= 5.1) & (DEPTH <= 5.7)
    radius = np.full((s, n), 0.6)
    radius[1, neck] = 0.6 * math.sqrt(0.6)  # that sector's area -40 %: total -10 %
    effective = np.sqrt(np.mean(radius**2, axis=0))
    wires = tuple(f"wire_{j + 1}" for j in range(s))
    measured = 45.0 + 5.0 * np.sin(np.pi * DEPTH / 10.0)[None, :, None] * np.ones(
        (len(times), n, s))
    measured[:, neck, 1] -= 2.0
    fitted = measured + 0.05
    measured[0, 3, 2] = np.nan
    cover = [{"wire": w, "angle": a, "value": c, "low": c - 0.01, "high": c + 0.02}
             for w, a in zip(wires, ANGLES)
             for c in [round(0.15 + 0.03 * math.sin(math.radians(a)), 6)]]
    rule_cover = [dict(c, value=0.16, low=0.16, high=0.16) for c in cover]
    rule_cover[3]["value"] = rule_cover[3]["low"] = rule_cover[3]["high"] = math.nan
    anomaly = {"top": _iv(5.1, 4.95, 5.25), "thickness": _iv(0.6, 0.4, 0.8),
               "area_change": _iv(-0.10, -0.13, -0.07), "angle": _iv(90.0, 70.0, 110.0),
               "circumference": 0.25}
    offset = {"x": _iv(0.0, -0.01, 0.01), "y": _iv(0.03, 0.02, 0.04),
              "magnitude": _iv(0.03, 0.02, 0.04)}
    return TipReport(
        verdict="anomaly", summary="one neck at 5.1 m (area -10 %)",
        anomalies=[anomaly],
        radius_profile={"depth": DEPTH.tolist(), "radius": effective.tolist(),
                        "low": (effective - 0.01).tolist(),
                        "high": (effective + 0.01).tolist()},
        sectors={"angles": list(ANGLES), "depth": DEPTH.tolist(), "radius": radius,
                 "low": radius - 0.015, "high": radius + 0.015},
        cover=cover, cage_offset=offset,
        linear_rule={"verdict": "intact", "anomalies": [],
                     "radius_profile": {"depth": DEPTH.tolist(),
                                        "radius": np.full(n, 0.6).tolist(),
                                        "low": np.full(n, 0.6).tolist(),
                                        "high": np.full(n, 0.6).tolist()},
                     "cover": rule_cover,
                     "cage_offset": {"x": _iv(0.0), "y": _iv(0.01),
                                     "magnitude": _iv(0.01)}},
        parameters={"heat_scale": _iv(1.02, 0.97, 1.07),
                    "soil_temperature": _iv(18.0, 17.2, 18.8)},
        misfit=0.11, seconds=1.5,
        records=[{"depth": DEPTH, "times": np.asarray(times), "measured": measured,
                  "fitted": fitted, "wires": wires}],
        notes=["hand-built for the CLI's tests"])


def write_wires(path, wires=4, times=None):
    """A thermal-wire CSV (``depth_m, wire_k_C ... [, time_h]``) of a warm shaft."""
    header = (["time_h"] if times else []) + ["depth_m"] + [
        f"wire_{j + 1}_C" for j in range(wires)]
    rows = []
    for t in times or [None]:
        for z in DEPTH:
            temps = [45.0 + 5.0 * math.sin(math.pi * z / 10.0) + 0.1 * j
                     for j in range(wires)]
            rows.append(([t] if t is not None else []) + [z] + temps)
    path.write_text(",".join(header) + "\n" + "".join(
        ",".join(f"{v:g}" for v in row) + "\n" for row in rows))
    return path


@pytest.fixture
def fake_invert(monkeypatch):
    """Replace ``inverse.tip.invert``; the calls' arguments land in the list."""
    calls = []

    def fake(records, **kwargs):
        calls.append({"records": records, **kwargs})
        return hand_report()

    monkeypatch.setattr(inverse.tip, "invert", fake)
    return calls


def run(argv):
    """(status, stdout, stderr) of ``dshaft ARGV``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main(argv)
    return status, out.getvalue(), err.getvalue()


def _interval(q):
    assert set(q) == {"value", "low", "high"}
    assert all(isinstance(q[k], float) for k in q)
    assert q["low"] <= q["value"] <= q["high"]


def test_plumbing_json_is_one_object_with_the_contract_keys(tmp_path, fake_invert):
    wires = write_wires(tmp_path / "w.csv")
    status, out, err = run(["invert", "tip", str(wires), *SHAFT, "--time-h", "24",
                            "--wire-angles", "0,90,180,270", "--json",
                            "--no-progress"])
    assert status == 0, err
    report = json.loads(out)  # the whole of stdout: exactly one JSON object
    assert CONTRACT_KEYS <= set(report)
    assert report["verdict"] in TIP_VERDICTS
    for a in report["anomalies"]:
        for name in ("top", "thickness", "area_change", "angle"):
            _interval(a[name])
    assert set(report["radius_profile"]) == {"depth", "radius", "low", "high"}
    assert len(report["radius_profile"]["radius"]) == DEPTH.size
    assert [c["wire"] for c in report["cover"]] == ["wire_1", "wire_2", "wire_3",
                                                    "wire_4"]
    for k in ("x", "y", "magnitude"):
        _interval(report["cage_offset"][k])
    assert {"verdict", "anomalies", "radius_profile", "cover",
            "cage_offset"} <= set(report["linear_rule"])
    # NaN is not JSON: the rule's missing cover is null.
    assert report["linear_rule"]["cover"][3]["value"] is None
    # What the CLI handed the inversion.
    call = fake_invert[0]
    assert call["records"].wires == ("wire_1", "wire_2", "wire_3", "wire_4")
    assert call["shaft"].length == 10.0 and call["shaft"].diameter == 1.2
    assert call["cage"] == inverse.tip.Cage(diameter=0.9, angles=ANGLES)
    assert call["time_h"] == 24.0 and call["spacing"] is None  # the default
    assert call["progress"] is None and call["mix"] is None and call["site"] is None


def test_plumbing_mix_file_and_pour_volume_reach_the_inversion(tmp_path, fake_invert):
    wires = write_wires(tmp_path / "w.csv", times=[12.0, 24.0])
    mix = tmp_path / "mix.toml"
    mix.write_text("[mix]\nbinder = 380.0\nw_cm = 0.45\n[soil]\nconductivity = 1.8\n"
                   "[site]\nplacement_temperature = 22.0\nh_conv = 8.0\n")
    status, out, err = run(["invert", "tip", str(wires), *SHAFT, "--mix", str(mix),
                            "--pour-volume", "12.0", "--spacing", "0.12",
                            "--no-progress"])
    assert status == 0, err
    call = fake_invert[0]
    assert call["mix"] == Mix(binder=380.0, w_cm=0.45)
    assert call["soil"] == Soil(conductivity=1.8)
    assert call["site"] == {"placement_temperature": 22.0, "h_conv": 8.0}
    assert call["pour_volume"] == 12.0 and call["spacing"] == 0.12
    assert call["time_h"] is None and call["cage"].angles is None
    np.testing.assert_allclose(call["records"].times, [12 * 3600.0, 24 * 3600.0])
    # Without --json the text report is printed.
    assert out.startswith(str(hand_report()))


def test_plumbing_report_file_and_plots_are_written(tmp_path, fake_invert):
    wires = write_wires(tmp_path / "w.csv")
    status, out, err = run(["invert", "tip", str(wires), *SHAFT, "--time-h", "24",
                            "--json", "--no-progress", "-o", str(tmp_path / "r.h5"),
                            "--plots", str(tmp_path / "plots")])
    assert status == 0, err
    printed = json.loads(out)
    back = load_report(tmp_path / "r.h5")
    assert back == printed
    for name in ("radius.png", "sectors.png", "temperatures.png",
                 "cross_section.png"):
        assert (tmp_path / "plots" / name).read_bytes()[:8] == PNG_SIGNATURE
    # Where the files went is on stderr: stdout stays one JSON object.
    assert "wrote" in err and "plots:" in err


def test_plumbing_progress_bar_is_a_callback(tmp_path, fake_invert):
    wires = write_wires(tmp_path / "w.csv")
    status, _, err = run(["invert", "tip", str(wires), *SHAFT, "--time-h", "24"])
    assert status == 0, err
    progress = fake_invert[0]["progress"]
    assert callable(progress)
    progress(3, 12, 41.5)  # the signature inverse.tip.invert calls it with


@pytest.mark.parametrize("extra, says", [
    (["--bogus"], "--bogus"),
    (["--diameter", "-1.2"], "--diameter"),
    (["--cage-diameter", "0"], "--cage-diameter"),
    (["--cage-diameter", "1.3"], "must be < --diameter"),
    (["--wire-angles", "0,90,180"], "--wire-angles gives 3 angles"),
    (["--wire-angles", "0,90,90,270"], "one angle twice"),
    (["--wire-angles", "0,90,180,400"], "[0, 360)"),
    (["--pour-volume", "11300"], "--pour-volume=11300"),
    (["--spacing", "0.5"], "--spacing=0.5"),
    (["--time-h", "-3"], "--time-h"),
    (["-o", "report.txt"], ".json"),
    (["--length", "5"], "below the toe"),
], ids=["unknown_option", "negative_diameter", "zero_cage", "cage_outside_shaft",
        "wire_angle_count", "repeated_angle", "angle_range", "pour_volume_in_litres",
        "coarse_spacing", "negative_time", "report_suffix", "wires_below_the_toe"])
def test_bad_arguments_are_one_line_with_status_2(tmp_path, fake_invert, extra, says):
    wires = write_wires(tmp_path / "w.csv")
    argv = ["invert", "tip", str(wires), *SHAFT, "--no-progress"]
    if "--time-h" not in extra:
        argv += ["--time-h", "24"]
    status, out, err = run(argv + extra)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("dshaft: error:")
    assert says in err and "Traceback" not in err
    assert fake_invert == []  # nothing was inverted


@pytest.mark.parametrize("toml, says", [
    ("[mix]\nbinderr = 400.0\n", "did you mean 'binder'"),
    ("[soil]\nconductivty = 1.5\n", "did you mean 'conductivity'"),
    ("[site]\nplacement_temp = 20.0\n", "did you mean 'placement_temperature'"),
    ("[mixx]\nbinder = 400.0\n", "did you mean 'mix'"),
    ("[mix]\nbinder = -5.0\n", "binder"),
    ("[mix]\nbinder = 'lots'\n", "binder"),
    ("[site]\nplacement_temperature = 90.0\n", "placement_temperature=90.0"),
    ("[site]\nh_conv = -1.0\n", "h_conv=-1.0"),
    ("[site]\nair_temperature = {times = [0.0], values = [20.0]}\n", "air_temperature"),
    ("mix = 3\n", "[mix]"),
    ("[mix\nbinder = 400\n", "not valid TOML"),
], ids=["mix_key", "soil_key", "site_key", "table", "negative_binder", "string_value",
        "hot_placement", "negative_h_conv", "short_air_series", "not_a_table",
        "syntax"])
def test_bad_mix_file_is_one_line_naming_the_key(tmp_path, fake_invert, toml, says):
    wires = write_wires(tmp_path / "w.csv")
    mix = tmp_path / "mix.toml"
    mix.write_text(toml)
    status, _, err = run(["invert", "tip", str(wires), *SHAFT, "--time-h", "24",
                          "--mix", str(mix), "--no-progress"])
    assert status == 2 and err.count("\n") == 1, err
    assert says in err and "mix.toml" in err and "Traceback" not in err
    assert fake_invert == []


def test_bad_records_are_one_line_with_status_2(tmp_path, fake_invert):
    cases = {
        "missing": (["nope.csv"], ["--time-h", "24"], "nope.csv"),
        "no_time": (["w.csv"], [], "--time-h"),
        "time_twice": (["t.csv"], ["--time-h", "24"], "has its times"),
        "wire_counts": (["t.csv", "t8.csv"], [], "wires"),
        "joint_without_times": (["t.csv", "w.csv"], [], "each needs its time_h"),
        "missing_mix": (["w.csv"], ["--time-h", "24", "--mix", "no.toml"], "no.toml"),
    }
    write_wires(tmp_path / "w.csv")
    write_wires(tmp_path / "t.csv", times=[24.0])
    write_wires(tmp_path / "t8.csv", wires=8, times=[36.0])
    for name, (files, extra, says) in cases.items():
        status, _, err = run(["invert", "tip", *(str(tmp_path / f) for f in files),
                              *SHAFT, "--no-progress", *extra])
        assert status == 2 and err.count("\n") == 1, (name, err)
        assert says in err and "Traceback" not in err, (name, err)
    assert fake_invert == []


def test_entry_point_error_has_no_traceback(tmp_path):
    wires = write_wires(tmp_path / "w.csv")
    proc = subprocess.run([sys.executable, "-m", "dshaft.cli", "invert", "tip",
                           str(wires), *SHAFT, "--time-h", "24", "--wire-angles", "0,90"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "--wire-angles" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_read_mix_file_gives_the_as_designed_values(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text("[mix]\nbinder = 420.0\ntau = 40000.0\n"
                    "[site]\nair_temperature = {times = [0.0, 3600.0], "
                    "values = [20.0, 24.0]}\n")
    mix, soil, site = read_mix_file(path)
    assert mix == Mix(binder=420.0, tau=40000.0) and soil is None
    assert site == {"air_temperature": {"times": [0.0, 3600.0],
                                        "values": [20.0, 24.0]}}
    path.write_text("")
    assert read_mix_file(path) == (None, None, {})


def test_report_saves_and_loads_back_in_both_formats(tmp_path):
    report = hand_report(times=(43200.0, 86400.0))
    for name in ("r.json", "r.h5"):
        path = report.save(tmp_path / name)
        obj = load_report(path)
        assert obj == report.to_json() and obj["method"] == "tip"
        back = TipReport.load(path)
        assert back.to_json() == report.to_json()
    assert TipReport.load(tmp_path / "r.json").records == []
    (rec,) = TipReport.load(tmp_path / "r.h5").records
    original = report.records[0]
    assert rec["wires"] == list(original["wires"])
    for key in ("depth", "times", "measured", "fitted"):
        np.testing.assert_array_equal(rec[key], original[key])  # NaN included
    assert np.isnan(rec["measured"]).sum() == 1


def test_report_without_times_saves_and_a_sonic_echo_file_is_refused(tmp_path):
    report = hand_report()
    report.records[0]["times"] = None  # a record read at an unknown time
    back = TipReport.load(report.save(tmp_path / "r.hdf5"))
    assert "times" not in back.records[0] and back.records[0]["measured"].shape == (
        1, DEPTH.size, 4)
    (tmp_path / "echo.json").write_text(json.dumps({"verdict": "intact"}))
    with pytest.raises(Exception, match="not a TIP report"):
        TipReport.load(tmp_path / "echo.json")


def test_to_json_is_strict_json_with_numpy_and_nan():
    obj = hand_report().to_json()
    text = json.dumps(obj, allow_nan=False)  # raises on a NaN left behind
    back = json.loads(text)
    assert back["sectors"]["radius"][1][0] == pytest.approx(0.6)
    assert back["linear_rule"]["cover"][3] == {"wire": "wire_4", "angle": 270.0,
                                               "value": None, "low": None,
                                               "high": None}
    assert "records" not in back


def test_text_report_shows_ours_beside_the_linear_rule():
    text = str(hand_report())
    lines = text.splitlines()
    assert lines[0] == "verdict: anomaly - one neck at 5.1 m (area -10 %)"
    assert "linear rule's verdict: intact" in text
    assert ("top 5.10 [4.95, 5.25] m, thickness 0.60 [0.40, 0.80] m, area change "
            "-10.0 [-13.0, -7.0] %, angle 90 [70, 110] deg, 25 % of the "
            "circumference") in text
    assert "linear rule's anomalies: none" in text
    offsets = [line for line in lines if "y 30 [20, 40] mm" in line or "y 10 mm" in line]
    assert len(offsets) == 2  # ours with its interval, the rule's a single number
    wire_2 = next(line for line in lines if line.strip().startswith("wire_2"))
    assert "90 deg" in wire_2 and "0.180 [0.170, 0.200] m" in wire_2
    assert wire_2.rstrip().endswith("0.160 m")
    wire_4 = next(line for line in lines if line.strip().startswith("wire_4"))
    assert wire_4.rstrip().endswith("- m")  # the rule gives no cover there
    assert "smallest effective radius 0.569 m at 5.10 m" in text
    assert "misfit 0.110 C rms" in text and "note: hand-built" in text


def test_plots_of_a_report_and_of_an_empty_one(tmp_path):
    from inverse.tip_plots import NAMES, plot_tip_report

    report = hand_report(times=tuple(3600.0 * np.arange(6, 36, 6)))
    empty = dataclasses.replace(report, anomalies=[], radius_profile={}, sectors={},
                                cover=[], cage_offset={}, linear_rule={}, records=[])
    loaded = report.save(tmp_path / "r.json")
    for name, rep, kwargs in (
            ("full", report, {"diameter": 1.2, "cage_diameter": 0.9}),
            ("inferred_cage", report, {}),
            ("from_json", TipReport.load(loaded), {}),
            ("empty", empty, {})):
        paths = plot_tip_report(rep, tmp_path / name, **kwargs)
        assert [p.name for p in paths] == list(NAMES)
        assert all(p.read_bytes()[:8] == PNG_SIGNATURE for p in paths), name


def test_the_inferred_cage_radius_is_the_section_less_the_cover():
    from inverse.tip_plots import _around, _section

    report = hand_report()
    angles, mean, _, at = _section(report)
    assert at == pytest.approx(5.1)
    # Between the 0 and 90 deg sectors the radius is linear in angle.
    assert _around(angles, mean, [45.0])[0] == pytest.approx(0.5 * (mean[0] + mean[1]))
    assert _around(angles, mean, [360.0])[0] == pytest.approx(mean[0])


@pytest.mark.slow
def test_end_to_end_inversion_of_a_short_coarse_record(tmp_path):
    """The real ``inverse.tip.invert`` through the command line on a synthetic
    record of a short intact shaft (coarse: a test of the whole path, not of the
    inversion's accuracy, which ``dshaft validate`` measures)."""
    from inverse import tip_synthetic as synthetic
    from inverse.tip_records import load_tip, write_tip_csv

    shaft = synthetic.TipShaft(name="e2e", length=4.0, diameter=0.9,
                               cage_diameter=0.75)
    record = synthetic.record(shaft, spacing=0.1, seed=1)
    path = write_tip_csv(record, tmp_path / "w.csv")
    status, out, err = run(["invert", "tip", str(path), "--length", "4",
                            "--diameter", "0.9", "--cage-diameter", "0.75",
                            "--spacing", "0.15", "--json", "--no-progress",
                            "-o", str(tmp_path / "r.h5")])
    assert status == 0, err
    report = json.loads(out)
    assert report["verdict"] in TIP_VERDICTS and report["seconds"] > 0.0
    assert CONTRACT_KEYS <= set(report)
    radius = np.asarray(report["radius_profile"]["radius"], float)
    assert radius.size == record.depth.size
    assert np.all(np.abs(radius - 0.45) < 0.1)  # a 0.9 m shaft, within 100 mm
    assert [c["wire"] for c in report["cover"]] == list(record.wires)
    assert load_report(tmp_path / "r.h5") == report
    back = TipReport.load(tmp_path / "r.h5")
    np.testing.assert_array_equal(back.records[0]["measured"],
                                  load_tip(path).temperature)
