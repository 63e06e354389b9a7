"""The TIP validation cases and benchmark scoring (``inverse.tip_validation``,
``inverse.tip_bench``) on hand-made truths and reports: matching, bins, false
positives, errors and interval coverage, the table's targets, the quick choice,
the saved rows and the CLI. One slow test runs a fast validation case end to end.
"""

from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from dshaft.errors import InputError
from inverse import tip_bench, tip_synthetic, tip_validation
from inverse.tip_validation import (
    cover_errors,
    match_anomalies,
    near_anomalies,
    offset_errors,
    overlaps,
    radius_errors,
)


def q(value, low=None, high=None) -> dict:
    """An interval; without bounds, a fixed number (the linear rule's)."""
    return {"value": value, "low": value if low is None else low,
            "high": value if high is None else high}


def reported(top, thickness, change, angle=0.0) -> dict:
    return {"top": q(top), "thickness": q(thickness), "area_change": q(change),
            "angle": q(angle)}


def true(top, thickness, change, angle=None) -> dict:
    return {"top": top, "thickness": thickness, "area_change": change, "angle": angle}


# --- matching ---------------------------------------------------------------------


def test_overlap_needs_the_sign_and_a_depth_range_within_the_window():
    neck = true(4.0, 1.0, -0.10)  # band 4-5 m, widened to 3.7-5.3 m
    assert overlaps(neck, reported(4.2, 0.3, -0.08))
    assert not overlaps(neck, reported(4.2, 0.3, +0.08))  # a bulge is not a neck
    assert overlaps(neck, reported(5.25, 0.5, -0.05))  # starts within 0.3 m below
    assert not overlaps(neck, reported(5.35, 0.5, -0.05))
    assert overlaps(neck, reported(3.0, 0.75, -0.05))  # ends at 3.75 m
    assert not overlaps(neck, reported(3.0, 0.65, -0.05))
    assert not overlaps(neck, reported(3.0, 0.65, -0.05), window=0.0)
    assert overlaps(neck, reported(3.0, 0.65, -0.05), window=0.4)


def test_match_takes_the_nearest_centre_and_flags_the_spurious():
    truth = [true(2.0, 1.0, -0.1), true(7.0, 0.5, 0.06)]
    found = [reported(8.5, 0.3, 0.05),   # spurious: beyond 7.8 m
             reported(2.6, 0.6, -0.05),  # centre 2.9 m
             reported(2.1, 0.6, -0.09),  # centre 2.4 m: the nearer
             reported(6.9, 0.3, -0.04)]  # wrong sign for the bulge: spurious
    matches, spurious = match_anomalies(truth, found)
    assert matches == [2, None]
    assert spurious == [0, 3]
    assert match_anomalies([], found)[1] == [0, 1, 2, 3]
    assert match_anomalies(truth, []) == ([None, None], [])


# --- errors and coverage -------------------------------------------------------------


def _truth(anomalies=(), cover=(0.075, 0.075, 0.075, 0.075), offset=(0.0, 0.0)):
    depth = np.linspace(0.0, 10.0, 201)
    radius = np.full_like(depth, 0.6)
    return {"depth": depth.tolist(), "effective_radius": radius.tolist(),
            "cover": list(cover), "cage_offset": list(offset),
            "anomalies": [true(*a) for a in anomalies]}


def test_radius_errors_against_a_known_offset_and_band():
    truth = _truth([(4.0, 1.0, -0.1)])
    depth = np.arange(0.15, 10.0, 0.3)
    # 3 mm too large at every depth, 12 mm too small within the band's window
    near = (depth >= 3.7) & (depth <= 5.3)
    radius = 0.6 + np.where(near, -0.012, 0.003)
    band = 0.005
    profile = {"depth": depth.tolist(), "radius": radius.tolist(),
               "low": (radius - band).tolist(), "high": (radius + band).tolist()}
    out = radius_errors(profile, truth)
    n_near = near.sum()
    expect = math.sqrt((n_near * 0.012**2 + (depth.size - n_near) * 0.003**2)
                       / depth.size)
    assert out["rms"] == pytest.approx(expect, rel=1e-9)
    assert out["rms_near"] == pytest.approx(0.012, rel=1e-9)
    assert out["covered"] == [not v for v in near]  # 12 mm lies outside +-5 mm
    np.testing.assert_array_equal(near_anomalies(depth, truth["anomalies"]), near)
    assert radius_errors(profile, _truth())["rms_near"] is None


def test_radius_errors_interpolate_the_truth():
    truth = _truth()
    truth["effective_radius"] = (0.6 + 0.001 * np.asarray(truth["depth"])).tolist()
    depth = np.array([0.123, 4.567, 9.99])
    r = 0.6 + 0.001 * depth
    out = radius_errors({"depth": depth.tolist(), "radius": r.tolist(),
                         "low": (r - 1e-9).tolist(), "high": (r + 1e-9).tolist()},
                        truth)
    assert out["rms"] == pytest.approx(0.0, abs=1e-12)
    assert all(out["covered"])
    out = radius_errors({"depth": depth.tolist(), "radius": r.tolist(),
                         "low": (r + 1e-6).tolist(), "high": (r + 2e-6).tolist()},
                        truth)
    assert not any(out["covered"])


def test_cover_and_offset_errors():
    truth = _truth(cover=(0.05, 0.07, 0.09, 0.11), offset=(0.03, -0.04))
    cover = [q(0.06, 0.055, 0.065), q(0.07, 0.06, 0.08), q(0.08, 0.07, 0.085),
             q(0.11)]
    out = cover_errors(cover, truth)
    assert out["mean_abs"] == pytest.approx((0.01 + 0.0 + 0.01 + 0.0) / 4)
    assert out["covered"] == [False, True, False, True]
    with pytest.raises(ValueError, match="3 covers"):
        cover_errors(cover[:3], truth)
    offset = {"x": q(0.0, -0.01, 0.05), "y": q(0.0, -0.01, 0.01), "magnitude": q(0.0)}
    out = offset_errors(offset, truth)
    assert out["error"] == pytest.approx(0.05)  # the 3-4-5 triangle
    assert out["covered"] == [True, False]


# --- bins and the quick set --------------------------------------------------------


def test_percent_bins_and_kinds():
    assert [tip_bench.percent(c) for c in (0.02, -0.034, 0.035, -0.1049, 0.2)] == [
        2, 3, 4, 10, 20]
    assert [tip_bench.area_bin(c) for c in (0.02, 0.03, 0.04, 0.055, 0.10, 0.105,
                                            -0.2)] == [0, 0, 1, 2, 2, 3, 3]
    assert tip_bench.area_bin(0.01) is None and tip_bench.area_bin(0.3) is None
    assert [tip_bench.kind(true(1, 1, c, a)) for c, a in
            ((-0.1, None), (-0.1, 90.0), (0.1, None), (0.1, 90.0))] == list(
        tip_bench.KINDS)
    a = tip_synthetic.Anomaly(2.0, 1.0, -0.05, angle=30.0, half_width=60.0)
    assert tip_bench.kind(a) == "inclusion"


def test_quick_choice_covers_both_wire_counts_and_the_kinds():
    shafts = tip_synthetic.catalogue()
    quick = tip_bench.chosen(shafts, True)
    intact = [s for s in quick if s.intact]
    anomalous = [s for s in quick if not s.intact]
    assert sorted(s.wires for s in intact) == [4, 8]
    assert sorted((tip_bench.kind(s.anomalies[0]), s.wires) for s in anomalous) == \
        sorted(tip_bench.QUICK_KINDS)
    assert all(0.04 <= abs(s.anomalies[0].area_change) <= 0.10 for s in anomalous)
    assert len(tip_bench.chosen(shafts, False)) == len(shafts) == 26
    assert [s.name for s in tip_bench.chosen(shafts, True, ["T07", "T03"])] == [
        "T03", "T07"]
    with pytest.raises(InputError, match="only='T99'"):
        tip_bench.chosen(shafts, False, ["T03", "T99"])


# --- the table ---------------------------------------------------------------------


def _answer(anomalies, radius_error=0.0, cover=0.075, offset=(0.0, 0.0), band=None):
    depth = np.arange(0.15, 10.0, 0.3)
    r = np.full_like(depth, 0.6 + radius_error)
    lo = r if band is None else r - band
    hi = r if band is None else r + band
    return {"verdict": "anomaly" if anomalies else "intact", "anomalies": anomalies,
            "radius_profile": {"depth": depth.tolist(), "radius": r.tolist(),
                               "low": list(lo), "high": list(hi)},
            "cover": [q(cover, cover - 0.01, cover + 0.01) if band else q(cover)] * 4,
            "cage_offset": {"x": q(offset[0], offset[0] - 0.01, offset[0] + 0.01)
                            if band else q(offset[0]),
                            "y": q(offset[1], offset[1] - 0.01, offset[1] + 0.01)
                            if band else q(offset[1]),
                            "magnitude": q(math.hypot(*offset))}}


def _row(name, wires, anomalies, ours, linear, verdict="anomaly", seconds=100.0):
    report = _answer(ours, 0.004, 0.080, (0.002, 0.0), band=0.006)
    report["linear_rule"] = _answer(linear, 0.015, 0.095, (0.02, 0.0))
    return {"name": name, "seed": int(name[1:]), "wires": wires,
            "truth": _truth(anomalies), "verdict": verdict, "seconds": seconds,
            "report": report}


def _rows():
    return [
        # a 4 % neck on 8 wires: ours finds it, the rule does not
        _row("T01", 8, [(4.0, 1.0, -0.04)], [reported(4.1, 0.9, -0.035)], []),
        # a 12 % bulge on 4 wires: both find it, the rule adds a spurious neck
        _row("T02", 4, [(6.0, 0.8, 0.12)], [reported(5.9, 0.9, 0.10)],
             [reported(5.8, 0.6, 0.09), reported(2.0, 0.3, -0.05)]),
        # intact controls: the rule reports an anomaly on one
        _row("T03", 4, [], [], [reported(8.0, 0.3, -0.04)], verdict="intact"),
        _row("T04", 8, [], [], [], verdict="inconclusive", seconds=700.0),
        {"name": "T05", "seed": 5, "wires": 4, "truth": _truth(),
         "verdict": None, "error": "RuntimeError: boom", "seconds": None},
    ]


def test_summarise_scores_both_methods_side_by_side():
    table = {r["name"]: r for r in tip_bench.summarise(_rows())}
    pick = lambda name: (table[name]["ours"], table[name]["linear_rule"])
    assert pick("detect_4-5%_8w") == (1.0, 0.0)
    assert pick("detect_11-20%_4w") == (1.0, 1.0)
    assert pick("detect_2-3%_4w") == (None, None) and table["detect_2-3%_4w"]["n"] == 0
    assert pick("detect_neck") == (1.0, 0.0)
    assert pick("detect_all") == (1.0, 0.5)
    assert pick("false_positive_rate") == (0.0, 0.5)
    assert table["false_positive_rate"]["n"] == 2  # the failed shaft is not scored
    assert pick("spurious_per_shaft") == (0.0, 0.5)
    assert table["top_error_median"]["ours"] == pytest.approx(0.1)
    assert table["area_error_median"]["ours"] == pytest.approx(0.0125)
    assert pick("top_error_median") == pytest.approx((0.1, 0.2))
    assert pick("area_error_median") == pytest.approx((0.0125, 0.03))
    assert table["radius_rms"]["ours"] == pytest.approx(4.0)
    assert table["radius_rms"]["linear_rule"] == pytest.approx(15.0)
    assert table["radius_rms"]["met"] == "yes"
    assert table["cover_error"]["ours"] == pytest.approx(5.0)
    assert table["cover_error"]["linear_rule"] == pytest.approx(20.0)
    assert table["offset_error"]["ours"] == pytest.approx(2.0)
    assert table["offset_error"]["linear_rule"] == pytest.approx(20.0)
    assert table["offset_error_off_centre"]["n"] == 0
    # bands of +-6 mm hold a 4 mm error; covers +-10 mm hold 5 mm; offsets hold
    assert pick("coverage_radius") == (1.0, None)
    assert pick("coverage_cover") == (1.0, None)
    assert pick("coverage_offset") == (1.0, None)
    assert table["inconclusive_rate_intact"]["ours"] == 0.5
    assert table["seconds_max"]["ours"] == 700.0
    assert table["failed_inversions"]["ours"] == 1.0
    assert table["failed_inversions"]["met"] == "no"
    # the targets
    assert table["target: detect 4 % with 8 wires"]["met"] == "met"
    assert table["target: detect 5 % with 4 wires"]["met"] == "met"
    assert table["target: radius error < 10 mm"]["met"] == "met"
    assert table["target: <= 5 % false positives"]["met"] == "met"
    ahead = table["target: ahead of the linear rule on every figure"]
    assert ahead["met"] == "met" and ahead["ours"] == 1.0
    assert table["target: < 10 min per inversion"]["met"] == "missed"


def test_summarise_says_where_ours_is_behind_and_misses():
    rows = _rows()[:2]
    rows[0]["report"]["anomalies"] = []  # the 4 % neck missed
    for r in rows:  # the rule's cover exact
        r["report"]["linear_rule"]["cover"] = [q(0.075)] * 4
    table = {r["name"]: r for r in tip_bench.summarise(rows)}
    assert table["target: detect 4 % with 8 wires"]["met"] == "missed"
    ahead = table["target: ahead of the linear rule on every figure"]
    assert ahead["met"] == "missed"
    assert "cover_error" in ahead["note"] and "detect_4-5%_8w" not in ahead["note"]
    assert table["target: <= 5 % false positives"]["met"] == "-"  # no intact shaft


def test_rows_file_round_trip_and_cli_score(tmp_path, capsys):
    path = tmp_path / "rows.json"
    tip_bench.save_rows(path, _rows(), {"quick": True})
    assert tip_bench.load_rows(path) == json.loads(json.dumps(_rows()))
    assert tip_bench.main(["--score", str(path)]) == 0
    out = capsys.readouterr().out
    assert "target: detect 4 % with 8 wires" in out and "linear_rule" in out
    assert tip_bench.main(["--only", "T99", "--rows", str(tmp_path / "x.json")]) == 2
    assert "only='T99'" in capsys.readouterr().out


def test_default_rows_path_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(tip_bench.ROWS_ENV, raising=False)
    assert str(tip_bench.default_path(True)).endswith("inverse_bench/tip_quick.json")
    assert str(tip_bench.default_path(False)).endswith("inverse_bench/tip.json")
    monkeypatch.setenv(tip_bench.ROWS_ENV, str(tmp_path / "r.json"))
    assert tip_bench.default_path(True) == tmp_path / "r.json"


def test_resume_keeps_saved_rows_and_runs_nothing_more(tmp_path):
    path = tmp_path / "rows.json"
    rows = _rows()[:1]
    rows[0]["name"] = "T03"
    tip_bench.save_rows(path, rows, {})
    out = tip_bench.tip_benchmark(False, path, ["T03"], resume=True)
    assert out["errors"] == "none"
    assert [r["name"] for r in tip_bench.load_rows(path)] == ["T03"]
    assert {r["name"]: r for r in out["rows"]}["detect_all"]["ours"] == 1.0


# --- the validation cases on made-up reports -------------------------------------


def _fake(name, report_fields):
    shaft = tip_validation.validation_shafts(True)[name]
    ans = _answer(**report_fields.pop("answer"))
    report = SimpleNamespace(misfit=0.1, seconds=1.0, summary="-",
                             **{**ans, **report_fields})
    return tip_validation.Inversion(shaft, tip_validation.plain_truth(shaft), {},
                                    report)


def test_fast_validation_shafts():
    fast, full = tip_validation.validation_shafts(True), tip_validation.validation_shafts(
        False)
    assert set(fast) == set(full) == set(tip_validation.SEEDS)
    for k in fast:
        assert fast[k].length == tip_validation.FAST_LENGTH and full[k].length == 10.0
        assert dataclasses.replace(fast[k], name=k, length=10.0,
                                   anomalies=full[k].anomalies) == full[k]
    (neck,) = fast["tip_neck"].anomalies
    assert (neck.top, neck.thickness, neck.area_change) == (2.5, 1.0, -0.10)
    assert math.hypot(*fast["tip_cage_offset"].cage_offset) == pytest.approx(0.05,
                                                                            abs=1e-4)
    assert fast["tip_intact"].intact


def test_neck_case_fails_without_a_neck_near_it(monkeypatch):
    far = _fake("tip_neck", {"verdict": "anomaly",
                             "answer": {"anomalies": [reported(0.5, 0.3, -0.1)]}})
    far.report.linear_rule = _answer([reported(2.6, 0.6, -0.07)])
    monkeypatch.setattr(tip_validation, "inverted", lambda name, fast: far)
    top, area = tip_validation.neck_cases(True, None, np.float64)
    assert (top.name, area.name) == ("tip_neck", "tip_neck_area")
    assert not top.passed and not area.passed and math.isnan(top.value)
    assert "no negative anomaly" in top.note and "top error 0.10 m" in top.note
    near = _fake("tip_neck", {"verdict": "anomaly",
                              "answer": {"anomalies": [reported(2.7, 0.9, -0.085)]}})
    near.report.linear_rule = _answer([])
    monkeypatch.setattr(tip_validation, "inverted", lambda name, fast: near)
    top, area = tip_validation.neck_cases(True, None, np.float64)
    assert top.value == pytest.approx(0.2) and top.passed
    assert area.value == pytest.approx(0.015) and area.passed
    assert "misses 2.5" in top.note  # a fixed interval at 2.7 m


def test_intact_and_cage_offset_cases_on_made_up_reports(monkeypatch):
    fake = _fake("tip_intact", {"verdict": "inconclusive", "answer": {"anomalies": []}})
    fake.report.linear_rule = _answer([])
    monkeypatch.setattr(tip_validation, "inverted", lambda name, fast: fake)
    (case,) = tip_validation.intact_case(True, None, np.float64)
    assert case.value == 0.0 and not case.passed
    fake.report.verdict = "intact"
    (case,) = tip_validation.intact_case(True, None, np.float64)
    assert case.value == 1.0 and case.passed
    inv = _fake("tip_cage_offset", {"verdict": "intact", "answer": {
        "anomalies": [], "offset": (0.0433 + 0.006, 0.025 + 0.008), "band": 0.01}})
    inv.report.linear_rule = _answer([], offset=(0.0, 0.0))
    monkeypatch.setattr(tip_validation, "inverted", lambda name, fast: inv)
    (case,) = tip_validation.cage_offset_case(True, None, np.float64)
    assert case.value == pytest.approx(0.010, abs=1e-9) and case.passed
    assert "linear rule's error 50.0 mm" in case.note


# --- end to end -----------------------------------------------------------------


@pytest.mark.slow
def test_fast_neck_validation_end_to_end():
    """The fast ``tip_neck`` cases from a record to the verdict (minutes)."""
    top, area = tip_validation.neck_cases(True, None, np.float64)
    assert top.passed, top.note
    assert area.passed, area.note
    inv = tip_validation.inverted("tip_neck", True)
    assert inv.report.verdict == "anomaly"
