"""The scoring of the inverse package's validation cases and benchmark
(``inverse.validation``, ``inverse.bench``) on hand-made reports: defect
matching (window, sign, one to one), interval coverage counting, the cases'
values and verdicts, the benchmark's table and its per-shaft rows file. No
inversion runs here except in the ``slow`` test of the fast producers."""

import json

import numpy as np
import pytest

import dshaft
from inverse import bench, synthetic
from inverse import validation as val
from inverse.prior import ShaftPrior
from inverse.report import Report


def q(value, low=None, high=None):
    """An interval, +-5 % of the value unless given."""
    return {"value": value, "low": value * 0.95 if low is None else low,
            "high": value * 1.05 if high is None else high}


def reported(kind, top, ratio, top_band=0.3, ratio_band=0.05):
    return {"kind": kind, "top": q(top, top - top_band, top + top_band),
            "thickness": q(1.0), "area_ratio": q(ratio, ratio - ratio_band,
                                                 ratio + ratio_band)}


def report(verdict, length, speed, defects=(), seconds=10.0):
    return Report(verdict=verdict, summary="", length=length, wave_speed=speed,
                  defects=list(defects), evidence={0: 0.0}, misfit=0.05,
                  seconds=seconds)


# --- matching and coverage ------------------------------------------------------------


def test_window_is_five_percent_of_the_length_but_at_least_half_a_metre():
    assert val.window(20.0) == pytest.approx(1.0)
    assert val.window(6.0) == pytest.approx(0.5)


def test_a_match_needs_the_top_within_the_window_and_the_right_sign():
    truth = [{"top": 5.0, "area_ratio": 0.7}]
    assert val.match_defects(truth, [reported("neck", 5.4, 0.75)], 0.5) == [0]
    assert val.match_defects(truth, [reported("neck", 5.6, 0.75)], 0.5) == [None]
    assert val.match_defects(truth, [reported("bulge", 5.1, 1.2)], 0.5) == [None]
    assert val.match_defects(truth, [reported("bulge", 5.1, 1.2)], 0.5,
                             same_sign=False) == [0]


def test_matching_is_one_to_one_closest_first():
    truth = [{"top": 5.0, "area_ratio": 0.7}, {"top": 5.8, "area_ratio": 0.8}]
    # the one report at 5.7 goes to the nearer truth (5.8), not the first
    assert val.match_defects(truth, [reported("neck", 5.7, 0.7)], 1.0) == [None, 0]
    both = [reported("neck", 5.7, 0.7), reported("neck", 4.9, 0.7)]
    assert val.match_defects(truth, both, 1.0) == [1, 0]
    shaft = synthetic.Shaft("x", 12.0, 0.6, 4000.0,
                            defects=(dshaft.Defect("neck", 5.0, 1.0, 0.7),))
    assert val.match_defects(list(shaft.defects), both, 1.0) == [1]


def test_coverage_counts_length_speed_and_matched_defects_only():
    shaft = {"length": 12.0, "wave_speed": 4000.0,
             "defects": [{"top": 5.0, "area_ratio": 0.7},
                         {"top": 9.0, "area_ratio": 1.3}]}
    rep = {"length": q(12.5, 12.1, 12.9), "wave_speed": q(4100.0),
           "defects": [reported("neck", 5.1, 0.6, ratio_band=0.05)]}
    checks = val.coverage_checks(shaft, rep, [0, None])
    assert checks == [("length", False), ("wave_speed", True), ("top", True),
                      ("area_ratio", False)]
    assert val.covered({"low": 1.0, "high": 2.0}, 2.0)


# --- the validation cases on fake inversions ------------------------------------------


@pytest.fixture
def fake(monkeypatch):
    """``fake(name, report)`` makes ``validation.inverted(name, ...)`` return it."""
    made = {}

    def inverted(name, fast):
        shaft = {**val.SHAFTS, **{s.name: s for s in val.coverage_shafts()}}[name]
        return val.Inversion(shaft, val._prior(shaft, 0), made[name])

    monkeypatch.setattr(val, "inverted", inverted)
    return made.__setitem__


def test_neck_cases_measure_top_over_length_and_area_ratio(fake):
    fake("V-neck", report("defect", q(12.1), q(3950.0),
                          [reported("bulge", 1.0, 1.2), reported("neck", 5.38, 0.74)]))
    depth, area = val.neck_cases(True, None, "float64")
    assert depth.value == pytest.approx(0.18 / 12.0) and depth.passed
    assert area.value == pytest.approx(0.04) and area.passed
    assert "V-neck" in depth.note and "5.38" in depth.note
    fake("V-neck", report("intact", q(12.1), q(3950.0)))
    depth, area = val.neck_cases(True, None, "float64")
    assert not depth.passed and not area.passed and "no neck" in depth.note


def test_two_defects_need_the_defect_verdict_and_both_signs(fake):
    found = [reported("neck", 4.2, 0.7), reported("neck", 9.6, 0.8)]
    fake("V-pair", report("defect", q(16.0), q(4000.0), found))
    (case,) = val.two_defects_case(True, None, "float64")
    assert case.value == 0.5 and not case.passed  # the bulge came back a neck
    found[1] = reported("bulge", 9.6, 1.3)
    fake("V-pair", report("defect", q(16.0), q(4000.0), found))
    assert val.two_defects_case(True, None, "float64")[0].passed
    fake("V-pair", report("inconclusive", q(16.0), q(4000.0), found))
    assert val.two_defects_case(True, None, "float64")[0].value == 0.0


def test_bulge_vs_neck_needs_both_kinds_right(fake):
    fake("V-bulge", report("defect", q(11.0), q(4200.0), [reported("bulge", 4.6, 1.3)]))
    fake("V-neck", report("defect", q(12.0), q(3900.0), [reported("bulge", 5.2, 1.1)]))
    (case,) = val.bulge_vs_neck_case(True, None, "float64")
    assert case.value == 0.5 and not case.passed


def test_length_case_notes_the_travel_time_and_the_interval(fake):
    # L 14 m, c 3700 m/s: an estimate 5 % long at 5 % faster keeps 2L/c
    fake("V-length", report("intact", q(14.7, 13.0, 15.0), q(3885.0)))
    (case,) = val.length_case(True, None, "float64")
    assert case.value == pytest.approx(0.05) and not case.passed
    assert "holds the truth" in case.note and "error 0.00%" in case.note
    assert "told length 14.56" in case.note


def test_coverage_case_passes_inside_its_window_only(fake):
    names = ["V-intact", "V-neck", "V-length", "V-pair", "V-bulge"]
    for name in names:
        s = val.SHAFTS[name]
        defects = [reported("neck" if d.area_ratio < 1 else "bulge", d.top,
                            d.area_ratio) for d in s.defects]
        fake(name, report("defect", q(s.length), q(s.wave_speed), defects))
    (case,) = val.coverage_case(True, None, "float64")
    assert case.value == 1.0 and case.passed and "18 of 18" in case.note
    s = val.SHAFTS["V-pair"]
    fake("V-pair", report("defect", q(s.length, 1.0, 2.0), q(s.wave_speed, 1.0, 2.0)))
    (case,) = val.coverage_case(True, None, "float64")
    # 12 of 14: 0.857 passes the fast window, not the full one
    assert case.value == pytest.approx(12 / 14) and case.passed
    assert "V-pair length" in case.note


def test_the_validation_shafts_keep_to_the_design():
    for s in list(val.SHAFTS.values()) + val.coverage_shafts():
        assert val.check_design(s) is s
    assert len({s.name for s in val.coverage_shafts()}) == 10
    with pytest.raises(ValueError, match="L/D"):
        val.check_design(synthetic.Shaft("stubby", 5.0, 0.6, 4000.0))
    prior = val._prior(val.SHAFTS["V-length"], 0)
    assert isinstance(prior, ShaftPrior) and prior.length == pytest.approx(14.56)


# --- the benchmark's table ------------------------------------------------------------


def bench_row(name, truth_defects, verdict, defects, length=20.0, seconds=12.0,
              diameter=1.0):
    shaft = synthetic.Shaft(name, length, diameter, 4000.0, defects=truth_defects)
    rep = report(verdict, q(length * 1.01), q(4000.0), defects, seconds).to_json()
    return {"name": name, "model": "1d", "truth": shaft.as_dict(), "verdict": verdict,
            "seconds": seconds, "report": rep}


def table(rows):
    return {r["name"]: r for r in bench.summarise(rows)}


def test_the_table_counts_detections_false_positives_and_errors():
    rows = [
        bench_row("S01", (), "intact", []),
        bench_row("S02", (), "defect", [reported("neck", 3.0, 0.8)]),
        bench_row("S03", (), "inconclusive", []),
        # 15 % loss at 5 D: found 0.3 m below it (1.5 % of L)
        bench_row("S04", (dshaft.Defect("neck", 4.5, 1.0, 0.85),), "defect",
                  [reported("neck", 4.8, 0.82, top_band=0.4)]),
        # 30 % loss at 12.5 D: found but "inconclusive": not a detection
        bench_row("S05", (dshaft.Defect("neck", 12.0, 1.0, 0.7),), "inconclusive",
                  [reported("neck", 12.1, 0.7)]),
        # 8 % bulge at 25 D reported as a neck: not a detection
        bench_row("S06", (dshaft.Defect("bulge", 24.5, 1.0, 1.08),), "defect",
                  [reported("neck", 24.5, 0.9)], length=30.0),
        {"name": "S07", "model": "1d", "verdict": None, "error": "InputError: x",
         "seconds": 1.0, "truth": synthetic.Shaft("S07", 20.0, 1.0, 4000.0).as_dict()},
    ]
    t = table(rows)
    assert t["false_positive_rate"]["value"] == pytest.approx(1 / 4)
    assert t["false_positive_rate"]["met"] == "no"
    assert t["inconclusive_rate_intact"]["value"] == pytest.approx(1 / 4)
    assert t["pod_area_10%-20%"]["value"] == 1.0
    assert t["pod_area_20%-45%"]["value"] == 0.0
    assert t["pod_area_5%-10%"]["value"] == 0.0
    assert t["pod_depth_0-10D"]["value"] == 1.0 and t["pod_depth_20-infD"]["n"] == 1
    assert t["pod_target"]["value"] == 0.5 and t["pod_target"]["n"] == 2
    assert t["depth_error_median"]["value"] == pytest.approx(0.015)
    assert t["depth_error_p90"]["met"] == "yes"
    assert t["area_ratio_error_median"]["value"] == pytest.approx(0.03)
    assert t["length_error_median"]["value"] == pytest.approx(0.01)
    assert t["length_error_p90"]["n"] == 6  # the failed shaft has no estimate
    assert t["length_from_prior"]["value"] == 0.0  # no prior in these rows
    # length: all 6 hold the truth (+-5 %); top and ratio of S04's one detection
    assert t["coverage_length"]["value"] == 1.0
    assert t["coverage_top"]["n"] == 1 and t["coverage_all"]["n"] == 8
    assert t["coverage_all"]["met"] == "no"
    assert t["failed_inversions"]["value"] == pytest.approx(1 / 7)
    assert t["seconds_max"]["value"] == 12.0


def test_a_length_reported_as_the_prior_s_is_counted():
    row = bench_row("S01", (), "inconclusive", [])
    told = {**row, "prior": {"length": row["report"]["length"]["value"]}}
    other = {**row, "prior": {"length": 20.0}}
    assert table([told, other])["length_from_prior"]["value"] == 0.5


def test_the_quick_subset_and_seeds():
    shafts = synthetic.catalogue()
    quick = bench.chosen(shafts, True)
    assert len(quick) == 8 and sum(s.intact for s in quick) == 2
    assert [s.name for s in quick] == sorted(s.name for s in quick)
    assert bench.chosen(shafts, False) == shafts
    assert bench.shaft_seed(shafts[6]) == 7


def test_the_benchmark_writes_its_rows_as_it_goes(monkeypatch, tmp_path):
    path = tmp_path / "rows.json"
    seen = []

    def invert_shaft(shaft, model="1d", max_defects=2):
        if path.exists():  # every earlier shaft is on disk already
            seen.append(len(bench.load_rows(path)))
        return bench_row(shaft.name, shaft.defects, "intact", [],
                         length=shaft.length, diameter=shaft.diameter)

    monkeypatch.setattr(bench, "invert_shaft", invert_shaft)
    result = bench.sonic_echo_benchmark(True, rows_path=path)
    assert seen == list(range(1, 8))
    rows = bench.load_rows(path)
    assert len(rows) == 8 and json.loads(path.read_text())["meta"]["quick"]
    assert result["rows"][:-1] == bench.summarise(rows)
    assert result["rows"][-1]["name"] == "inverse_3d"
    assert result["rows"][-1]["met"].startswith("skipped")
    t = table(rows)
    assert t["false_positive_rate"]["value"] == 0.0
    assert np.isclose(t["pod_target"]["value"] or 0.0, 0.0)


def test_the_3d_row_inverts_the_two_smallest_defective_shafts(monkeypatch):
    calls = []

    def invert_shaft(shaft, model="1d", max_defects=2):
        calls.append((shaft.name, model))
        (d, *_) = shaft.defects
        found = [reported("bulge" if d.area_ratio > 1 else "neck", d.top,
                          d.area_ratio)] if len(calls) == 1 else []
        return {**bench_row(shaft.name, shaft.defects, "defect", found,
                            length=shaft.length, diameter=shaft.diameter,
                            seconds=100.0 * len(calls)), "model": model}

    monkeypatch.setattr(bench, "invert_shaft", invert_shaft)
    monkeypatch.setattr(bench, "N_3D", 2)
    monkeypatch.setattr(bench.importlib.util, "find_spec", lambda name: object())
    shafts, rows, saved = synthetic.catalogue(), [], []
    row = bench.three_d_row(shafts, False, rows, lambda: saved.append(len(rows)))
    smallest = sorted((s for s in shafts if not s.intact),
                      key=lambda s: s.length * s.diameter)[:2]
    assert calls == [(s.name, "3d") for s in smallest]
    assert saved == [1, 2] and [r["model"] for r in rows] == ["3d", "3d"]
    assert row["value"] == 150.0 and row["n"] == 2
    assert row["met"].startswith("1/")
    assert bench.summarise(rows)[0]["n"] == 0  # 3-D rows stay out of the 1-D table
    assert bench.three_d_row(shafts, True, [], None)["met"].startswith("skipped")


@pytest.mark.slow
def test_the_fast_validation_producers_run_and_make_their_cases():
    from dshaft.validation.cli import run_cases

    cases = run_cases(fast=True, producers=val.PRODUCERS, dtype="float64")
    names = [c.name for c in cases]
    assert names == ["inverse_intact", "inverse_neck_depth", "inverse_neck_area",
                     "inverse_length_unknown_speed", "inverse_two_defects",
                     "inverse_bulge_vs_neck", "inverse_coverage"]
    assert all(c.note for c in cases)
