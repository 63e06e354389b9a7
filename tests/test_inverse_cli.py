"""``dshaft invert sonic-echo`` (``inverse.cli``) and its figures (``inverse.plots``).

One real inversion (the shipped intact 15 m record, at most one defect, about 20 s)
runs once for the module; the text output and the figures of a no-defect report
reuse its ``Report``. The bad-input cases fail before any inversion: one line,
status 2, no traceback.
"""

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import inverse.cli
from dshaft import cli
from inverse.report import VERDICTS, load_report
from inverse.synthetic import read_truth

ROOT = Path(__file__).resolve().parents[1]
INTACT = ROOT / "examples" / "records" / "intact_15m.csv"
# The engineer's soil log of the shipped 15 m records: the layering of their truth
# (a change at 6.5 m), its shear-wave speeds some 10 % off.
SHAFT = ["--length", "15", "--diameter", "0.9", "--soil", "0:6.5:200,6.5:25:240"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def inverted(tmp_path_factory):
    """(exit status, stdout, stderr, output folder, the ``Report``) of one run."""
    tmp = tmp_path_factory.mktemp("invert")
    reports = []

    def keep(*args, **kwargs):
        reports.append(invert(*args, **kwargs))
        return reports[-1]

    invert = inverse.cli.invert
    out, err = io.StringIO(), io.StringIO()
    argv = ["invert", "sonic-echo", str(INTACT), *SHAFT, "--max-defects", "1",
            "--json", "--no-progress", "--plots", str(tmp / "plots"),
            "-o", str(tmp / "r.h5")]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(inverse.cli, "invert", keep)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = cli.main(argv)
    return status, out.getvalue(), err.getvalue(), tmp, reports[0]


def _interval(q):
    assert set(q) == {"value", "low", "high"}
    assert all(isinstance(q[k], float) and math.isfinite(q[k]) for k in q)
    assert q["low"] <= q["value"] <= q["high"]


def test_json_is_one_object_with_every_field(inverted):
    status, out, _, _, _ = inverted
    assert status == 0
    report = json.loads(out)  # the whole of stdout: exactly one JSON object
    assert {"verdict", "summary", "length", "wave_speed", "defects", "evidence",
            "misfit", "seconds", "model"} <= set(report)
    assert report["verdict"] in VERDICTS and report["model"] == "1d"
    _interval(report["length"])
    _interval(report["wave_speed"])
    assert isinstance(report["defects"], list) and len(report["defects"]) <= 1
    for d in report["defects"]:
        assert set(d) == {"kind", "top", "thickness", "area_ratio"}
        assert d["kind"] in ("neck", "bulge", "soft_toe")
        for name in ("top", "thickness", "area_ratio"):
            _interval(d[name])
    tops = [d["top"]["value"] for d in report["defects"]]
    assert tops == sorted(tops)
    assert list(report["evidence"]) == ["0", "1"]  # by model order, 0..max_defects
    assert all(isinstance(v, float) for v in report["evidence"].values())
    assert 0.0 <= report["misfit"] < 1.0
    assert report["seconds"] > 0.0


def test_intact_record_reads_intact_with_the_truth_inside_the_intervals(inverted):
    report = json.loads(inverted[1])
    truth, _ = read_truth(INTACT)
    assert report["verdict"] == "intact" and report["defects"] == []
    assert report["length"]["low"] <= truth.length <= report["length"]["high"]
    speed = report["wave_speed"]
    assert speed["low"] <= truth.wave_speed <= speed["high"]


def test_report_file_and_plots_are_written(inverted):
    _, out, err, tmp, _ = inverted
    back = load_report(tmp / "r.h5")
    printed = json.loads(out)
    for key in ("verdict", "length", "wave_speed", "defects", "evidence", "misfit"):
        assert back[key] == printed[key]
    for name in ("records.png", "profile.png", "posterior.png"):
        path = tmp / "plots" / name
        assert path.read_bytes()[:8] == PNG_SIGNATURE
    # Where the files went is on stderr: stdout stays one JSON object.
    assert "wrote" in err and "plots:" in err


def test_text_output_prints_the_report(inverted, tmp_path, monkeypatch, capsys):
    report = inverted[4]
    monkeypatch.setattr(inverse.cli, "invert", lambda *a, **k: report)
    argv = ["invert", "sonic-echo", str(INTACT), *SHAFT, "--no-progress",
            "-o", str(tmp_path / "r.json")]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith(str(report)) and f"wrote {tmp_path / 'r.json'}" in out
    assert load_report(tmp_path / "r.json")["verdict"] == report.verdict


def test_plots_of_a_report_with_defects_and_without(inverted, tmp_path):
    from inverse.plots import plot_report

    report = inverted[4]
    n = 500
    top = {"value": 6.0, "low": 5.5, "high": 6.5}
    ratio = {"value": 0.7, "low": 0.6, "high": 0.8}
    necked = dataclasses.replace(
        report, defects=[{"kind": "neck", "top": top, "area_ratio": ratio,
                          "thickness": {"value": 0.5, "low": 0.3, "high": 0.8}}],
        samples=[{"top": np.linspace(5.5, 6.5, n), "area_ratio": np.full(n, 0.7)}])
    for name, rep in (("none", dataclasses.replace(report, defects=[], samples=[])),
                      ("neck", necked)):
        paths = plot_report(rep, tmp_path / name)
        assert [p.name for p in paths] == ["records.png", "profile.png",
                                           "posterior.png"]
        assert all(p.read_bytes()[:8] == PNG_SIGNATURE for p in paths)


def _short_record(path: Path, samples: int) -> Path:
    """A half-sine pulse at 50 kHz, ``samples`` long (1.2 ms at 60)."""
    t = np.arange(samples) * 2e-5
    v = np.where(t < 1e-3, np.sin(np.pi * t / 1e-3), 0.0) * 1e-4
    v = v + 1e-7 * np.random.default_rng(0).standard_normal(samples)
    path.write_text("time_s,velocity_m_s\n" + "".join(f"{a},{b}\n" for a, b in zip(t, v)))
    return path


@pytest.mark.parametrize("case, extra, says", [
    ("missing", [], "does not exist"),
    ("ok", ["--wave-speed-range", "4500:3500"], "--wave-speed-range"),
    ("ok", ["--wave-speed-range", "3500-4500"], "LOW:HIGH"),
    ("ok", ["--length", "-1"], "--length"),
    ("ok", ["--model", "2d"], "--model"),
    ("ok", ["--bogus"], "--bogus"),
    ("ok", ["-o", "report.txt"], ".json"),
    ("tiny", [], "at least 16"),
    ("short", [], "the record lasts"),
], ids=["missing_file", "reversed_range", "range_syntax", "negative_length",
        "unknown_model", "unknown_option", "report_suffix", "too_few_samples",
        "too_short_for_the_toe_echo"])
def test_bad_input_is_one_line_with_status_2(tmp_path, capsys, case, extra, says):
    record = {"missing": tmp_path / "nope.csv", "ok": INTACT,
              "tiny": _short_record(tmp_path / "tiny.csv", 10),
              "short": _short_record(tmp_path / "short.csv", 60)}[case]
    argv = ["invert", "sonic-echo", str(record), *SHAFT, "--no-progress", *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dshaft: error:")
    assert says in err and "Traceback" not in err


def test_entry_point_error_has_no_traceback(tmp_path):
    record = _short_record(tmp_path / "short.csv", 60)
    proc = subprocess.run([sys.executable, "-m", "dshaft.cli", "invert", "sonic-echo",
                           str(record), *SHAFT], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("dshaft: error:")
    assert "Traceback" not in proc.stderr
