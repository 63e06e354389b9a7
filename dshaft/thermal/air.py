"""Air temperature at a thermal scene's free surface: a constant or a series.

Builders turn the user's ``air_temperature`` (degC, or {"times", "values"} in s and
degC, e.g. ``daily_cycle``) into the config's ``air_times`` and the param
``air_temperature`` (``air_series``); the step reads it at time t by linear
interpolation (``air_temperature``), held constant beyond the series' ends.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from dshaft import checks
from dshaft.errors import InputError


def air_series(air_temperature):
    """(times array, param value) for a constant or tabulated air temperature."""
    if isinstance(air_temperature, dict):
        checks.unknown_keys("air_temperature", air_temperature, ["times", "values"])
        air_temperature = (air_temperature["times"], air_temperature["values"])
    if isinstance(air_temperature, (tuple, list)):
        times, values = (np.asarray(a, float) for a in air_temperature)
        if times.ndim != 1 or times.shape != values.shape or times.size < 2:
            raise InputError("air_temperature as a series needs (times, values) of "
                             "equal length >= 2")
        if np.any(np.diff(times) <= 0):
            raise InputError("air_temperature times must increase strictly")
        return times, values
    return np.zeros(0), float(air_temperature)


def daily_cycle(mean: float, amplitude: float, days: float, peak_hour: float = 15.0,
                every: float = 3600.0):
    """An air temperature series ``mean + amplitude cos(2 pi (t - peak)/1 day)``,
    as {"times", "values"} for ``air_temperature`` (s, degC)."""
    times = np.arange(0.0, days * 86400.0 + every, every)
    values = mean + amplitude * np.cos(2 * np.pi * (times - peak_hour * 3600.0) / 86400)
    return {"times": times, "values": values}


def air_temperature(config, params, time):
    """T_air(t), degC: the param, interpolated at ``time`` (s) for a series (the
    series' times in the working dtype of ``time``)."""
    if config.air_times.size:
        times = jnp.asarray(config.air_times, jnp.result_type(time))
        return jnp.interp(time, times, params["air_temperature"])
    return params["air_temperature"]
