"""``inverse.profile.impedance_profile``: the regularised impedance profile of a
necked shaft dips at the neck and stays near one elsewhere (a record from
pile_1d at 5 cm segments, 2 % noise). Slow: about a minute."""

import dataclasses

import numpy as np
import pytest

import dshaft
from dshaft.errors import InputError
from inverse import synthetic
from inverse.prior import ShaftPrior
from inverse.profile import impedance_profile

SOIL = (dshaft.SoilLayer(0.0, 12.0, 200.0),)


@pytest.mark.slow
def test_tv_profile_dips_at_the_neck():
    truth = synthetic.Shaft("p", 8.0, 0.5, 4000.0, soil=SOIL, defects=(
        dshaft.Defect("neck", 3.5, 1.0, 0.55),), pulse_width=0.5e-3)
    rec = dataclasses.replace(synthetic.record(truth, seed=5, resolution=0.05),
                              force=None)
    p = impedance_profile(rec, ShaftPrior(8.0, 0.5, soil=SOIL), "tv", weight=1.0)
    depth, value = p["depth"], p["value"]
    neck = (depth > 3.6) & (depth < 4.4)
    sound = ((depth > 1.0) & (depth < 2.8)) | ((depth > 5.5) & (depth < 7.0))
    assert value[neck].min() < 0.8
    assert np.median(np.abs(value[sound] - 1.0)) < 0.1
    assert np.all(p["low"] <= p["high"])


def test_profile_checks_its_arguments():
    rec = synthetic.record(synthetic.Shaft("q", 6.0, 0.4, 4000.0, soil=SOIL,
                                           pulse_width=0.45e-3), resolution=0.05)
    with pytest.raises(InputError, match="regulariser"):
        impedance_profile(rec, ShaftPrior(6.0, 0.4), "l1")
    with pytest.raises(InputError, match="weight"):
        impedance_profile(rec, ShaftPrior(6.0, 0.4), "tv", weight=-1.0)
