"""``inverse.sonic_echo.invert`` on records made by a finer model (pile_1d at
5 cm segments, 2 % noise, 4 blows, the prior's soil 25 % off): model selection
reports an intact shaft intact and a neck as a neck where it is; the report's
intervals, its JSON and HDF5 forms; and the errors of bad arguments."""

import dataclasses
import json

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from inverse import report as report_module
from inverse import sonic_echo, synthetic
from inverse.prior import ShaftPrior

SOIL = (dshaft.SoilLayer(0.0, 4.0, 180.0), dshaft.SoilLayer(4.0, 12.0, 260.0))
PRIOR_SOIL = (dshaft.SoilLayer(0.0, 4.0, 220.0), dshaft.SoilLayer(4.0, 12.0, 220.0))
NECK = dshaft.Defect("neck", 3.5, 0.6, 0.65)


def _record(defects, seed):
    truth = synthetic.Shaft("t", 9.0, 0.5, 3950.0, soil=SOIL, defects=defects,
                            pulse_width=0.55e-3)
    rec = synthetic.record(truth, seed=seed, resolution=0.05)
    return dataclasses.replace(rec, force=None)


def _invert(rec):
    return sonic_echo.invert(rec, ShaftPrior(9.0, 0.5, soil=PRIOR_SOIL), max_defects=1,
                             starts=4)


@pytest.fixture(scope="module")
def intact():
    return _invert(_record((), seed=11))


@pytest.fixture(scope="module")
def necked():
    return _invert(_record((NECK,), seed=12))


def test_intact_shaft_is_reported_intact(intact):
    assert intact.verdict == "intact", str(intact)
    assert intact.defects == []
    assert intact.evidence[0] > intact.evidence[1]
    # 2L/c is what the record fixes: the travel time within 1 %.
    tau = 2 * intact.length["value"] / intact.wave_speed["value"]
    assert tau == pytest.approx(2 * 9.0 / 3950.0, rel=0.01)
    assert intact.length["low"] <= 9.0 <= intact.length["high"]


def test_neck_is_found_at_its_depth_with_an_interval(necked):
    assert necked.verdict == "defect", str(necked)
    (d,) = necked.defects
    assert d["kind"] == "neck"
    length = necked.length["value"]
    # The depth as a fraction of the length is what a head record measures.
    assert d["top"]["value"] / length == pytest.approx(3.5 / 9.0, abs=0.02)
    for q in ("top", "thickness", "area_ratio"):
        assert d[q]["low"] <= d[q]["value"] <= d[q]["high"]
    assert d["area_ratio"]["high"] < 1.0
    assert necked.evidence[1] - necked.evidence[0] > sonic_echo.STRONG


def test_report_saves_to_json_and_hdf5(necked, tmp_path):
    for name in ("r.json", "r.h5"):
        path = necked.save(tmp_path / name)
        loaded = report_module.load_report(path)
        assert loaded["verdict"] == necked.verdict
        assert loaded["defects"] == json.loads(json.dumps(necked.defects))
    fitted = necked.records[0]["fitted"]
    assert fitted.shape == necked.records[0]["measured"].shape
    assert np.all(necked.profile["low"] <= necked.profile["high"])
    with pytest.raises(InputError, match="suffix"):
        necked.save(tmp_path / "r.txt")


@pytest.mark.parametrize("kwargs, match", [
    ({"model": "2d"}, "model"),
    ({"max_defects": 9}, "max_defects"),
    ({"max_defects": 1.5}, "max_defects"),
])
def test_bad_arguments_raise(kwargs, match):
    rec = _record((), seed=1)
    with pytest.raises(InputError, match=match):
        sonic_echo.invert(rec, ShaftPrior(9.0, 0.5), **kwargs)


def test_a_record_shorter_than_the_longest_toe_echo_raises():
    rec = _record((), seed=1)
    short = dataclasses.replace(rec, times=rec.times[:200], velocity=rec.velocity[:200])
    with pytest.raises(InputError, match="toe echo"):
        sonic_echo.invert(short, ShaftPrior(9.0, 0.5))


def test_prior_checks_its_ranges():
    with pytest.raises(InputError, match="wave_speed_range"):
        ShaftPrior(9.0, 0.5, wave_speed=4000.0, wave_speed_range=(4100.0, 4500.0))
    with pytest.raises(InputError, match="length_range"):
        ShaftPrior(9.0, 0.5, length_range=(10.0, 8.0))
    with pytest.raises(InputError, match="must be an inverse.ShaftPrior"):
        sonic_echo.invert(_record((), seed=1), {"length": 9.0})


@pytest.mark.slow
def test_two_hammers_are_inverted_jointly():
    """Two records of one shaft, blows of different pulse widths: one joint fit
    (one wave speed, length and defect set; a pulse per record). Slow (30 s):
    the default suite's budget."""
    truth = synthetic.Shaft("joint", 6.0, 0.4, 4000.0, soil=SOIL, defects=(
        dshaft.Defect("neck", 2.5, 0.5, 0.6),), pulse_width=0.45e-3)
    wide = dataclasses.replace(truth, pulse_width=0.7e-3)
    records = [dataclasses.replace(synthetic.record(s, seed=k, resolution=0.05),
                                   force=None) for k, s in enumerate((truth, wide))]
    report = sonic_echo.invert(records, ShaftPrior(6.0, 0.4, soil=PRIOR_SOIL),
                               max_defects=1, starts=3)
    assert len(report.records) == 2
    assert report.verdict == "defect", str(report)
    (d,) = report.defects
    assert d["top"]["value"] / report.length["value"] == pytest.approx(2.5 / 6.0,
                                                                       abs=0.03)
