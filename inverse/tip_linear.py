"""Practice's TIP analysis, the baseline a report shows beside the inversion.

Practice (Mullins 2010; ASTM D7949) reads an effective radius off each wire with a
linear temperature-to-radius rule: the wire's temperature rise above the soil,
scaled so that the average radius is the poured volume's (or the design's), with
the slope and the head and toe roll-off from a thermal model of the nominal shaft
(practice's "trial-and-error thermal modelling" near the ends; here the same model
the inversion uses, at the design values). The cage offset comes from the
antisymmetric part of the wires' readings, constant along the shaft, with the
model's radial gradient at the cage. An anomaly is a run of depths where the
cross-section's area (or one wire's) differs from the shaft's median by at least
``MIN_CHANGE`` and by three times its noise. The rule gives no intervals:
``low == high == value``.

The last record time is used (practice reads the profile at one time).
"""

from __future__ import annotations

import math

import numpy as np

MIN_CHANGE = 0.025  # smallest area change reported as an anomaly (both methods)


def _fixed(value) -> dict:
    v = float(value)
    return {"value": v, "low": v, "high": v}


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the runs of True in ``flags``."""
    out, start = [], None
    for i, f in enumerate(list(flags) + [False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append((start, i - 1))
            start = None
    return out


def extent(depth: np.ndarray, first: int, last: int) -> tuple[float, float]:
    """(top, thickness) m of readings ``first..last``: half a reading spacing
    beyond the outer flagged readings."""
    step = float(np.median(np.diff(depth))) if len(depth) > 1 else 0.3
    top = max(0.0, float(depth[first]) - step / 2)
    bottom = float(depth[last]) + step / 2
    return top, bottom - top


def _uniform_slope(model, jac0) -> np.ndarray:
    """(n_d, n_w) dT/dR, C/m, of each reading for a uniform radius change, from
    the Jacobian at the design values (last time)."""
    lay = model.layout
    n_d, n_w = len(model.wires.depth), len(model.wires.angles)
    j = jac0.reshape(-1, n_d, n_w, lay.size)[-1]
    # r = RADIUS_SD z at every knot: dT/dlogR = sum over radius columns / RADIUS_SD
    from inverse.tip_model import RADIUS_SD

    return j[..., : lay.n_radius].sum(-1) / RADIUS_SD / model.radius


def linear_rule(record, model, prediction0, jac0, pour_volume=None) -> dict:
    """Practice's answer (module docstring) in the report's shapes: verdict,
    anomalies, radius_profile, cover, cage_offset."""
    lay = model.layout
    n_d, n_w = len(model.wires.depth), len(model.wires.angles)
    temp = np.asarray(record.temperature, float)[-1]
    t0 = np.asarray(prediction0, float).reshape(-1, n_d, n_w)[-1]
    slope = _uniform_slope(model, jac0)
    soil_t = float(model.soil.temperature)
    length = model.length
    r_avg = (math.sqrt(pour_volume / (math.pi * length)) if pour_volume
             else model.radius)
    # Cage offset: the wires' antisymmetric part against the model's sensitivity.
    j = jac0.reshape(-1, n_d, n_w, lay.size)[-1]
    cols = [lay.index("cage_dx"), lay.index("cage_dy")]
    sds = [lay.globals[c - lay.n_radius].sd for c in cols]
    sens = np.stack([j[..., c] / sd for c, sd in zip(cols, sds)], -1)  # C/m
    dev = temp - np.nanmean(temp, axis=1, keepdims=True)
    dev0 = t0 - t0.mean(1, keepdims=True)
    ok = np.isfinite(dev)
    a_mat = sens[ok]
    offset = np.linalg.lstsq(a_mat, (dev - dev0)[ok], rcond=None)[0]
    temp_c = temp - sens @ offset
    # Radius per wire: rise scaled to the average radius, slope from the model.
    rise, rise0 = temp_c - soil_t, t0 - soil_t
    good = np.isfinite(rise) & (np.abs(slope) > 1e-9)
    a = (np.mean(rise[good] / slope[good])
         / ((r_avg - model.radius) + np.mean(rise0[good] / slope[good])))
    radius_w = model.radius + (rise - a * rise0) / (a * np.where(good, slope, 1.0))
    radius_w = np.where(good, radius_w, np.nan)
    area = np.nanmean(radius_w**2, axis=1)
    r_eff = np.sqrt(area)
    change = area / np.nanmedian(area) - 1.0
    wire_change = (radius_w / np.nanmedian(radius_w, axis=0)) ** 2 - 1.0
    # Noise of a wire's area change: 2 sigma_T / (slope R).
    noise_w = 2 * record.noise / np.abs(np.where(good, slope, np.inf)) / model.radius
    thr_w = np.maximum(MIN_CHANGE, 3 * noise_w)
    thr = np.maximum(MIN_CHANGE, 3 * np.nanmean(noise_w, 1) / math.sqrt(n_w))
    flag_w = np.abs(np.nan_to_num(wire_change)) >= thr_w
    flags = (np.abs(np.nan_to_num(change)) >= thr) | flag_w.any(1)
    anomalies = []
    for first, last in runs(flags):
        sl = slice(first, last + 1)
        k = first + int(np.nanargmax(np.abs(change[sl])))
        w = int(np.nanargmax(np.abs(wire_change[k])))
        top, thick = extent(record.depth, first, last)
        anomalies.append({"top": _fixed(top), "thickness": _fixed(thick),
                          "area_change": _fixed(change[k]),
                          "angle": _fixed(model.wires.angles[w])})
    ang = np.radians(model.wires.angles)
    wire_xy = offset[None] + model.wires.radius * np.stack([np.cos(ang), np.sin(ang)], 1)
    rho = np.hypot(wire_xy[:, 0], wire_xy[:, 1])
    cover = [{"wire": name, "angle": float(model.wires.angles[w]),
              **_fixed(np.nanmean(radius_w[:, w]) - rho[w])}
             for w, name in enumerate(record.wires)]
    return {
        "verdict": "anomaly" if anomalies else "intact",
        "anomalies": anomalies,
        "radius_profile": {"depth": [float(d) for d in record.depth],
                           "radius": [float(r) for r in r_eff],
                           "low": [float(r) for r in r_eff],
                           "high": [float(r) for r in r_eff]},
        "wire_radius": radius_w.tolist(),
        "cover": cover,
        "cage_offset": {"x": _fixed(offset[0]), "y": _fixed(offset[1]),
                        "magnitude": _fixed(np.hypot(*offset))},
    }
