"""From a TIP inversion's MAP and posterior draws to the ``TipReport``: the radius
profile and its band, anomalies, cover per wire, cage offset, the fitted mix and
site, and the verdict (the rules are in ``inverse.tip``'s docstring).

Every interval is the 5th-95th percentile of the quantity over the draws, with
the MAP's value (``inverse.report.interval``). Areas are the cross-section's,
``pi mean_theta R(z, theta)^2`` with R periodic linear in angle between sectors;
a sector's area change is ``(R_s / R_ref)^2 - 1``, as if that sector's radius held
all round; the reference ``R_ref`` is the shaft's own median effective radius
(so a uniformly larger or smaller shaft, a matter of the mix or the pour, is not
an anomaly; the mean radius is reported beside it).
"""

from __future__ import annotations

import math

import numpy as np

from inverse.report import TipReport, interval
from inverse.tip_linear import MIN_CHANGE, runs
from inverse.tip_model import HOUR, hat_matrix

RULE_OUT = 0.10  # an intact verdict needs the band to exclude changes this large
FINE_ANGLES = 72


def _angle_weights(angles_deg: np.ndarray, fine: np.ndarray) -> np.ndarray:
    """(n_fine, S) periodic linear interpolation weights from the sector angles."""
    a = np.sort(np.asarray(angles_deg, float) % 360.0)
    order = np.argsort(np.asarray(angles_deg, float) % 360.0)
    s = len(a)
    out = np.zeros((len(fine), s))
    if s == 1:
        out[:, 0] = 1.0
        return out
    ext = np.concatenate([a, [a[0] + 360.0]])
    f = np.asarray(fine, float) % 360.0
    f = np.where(f < a[0], f + 360.0, f)
    k = np.clip(np.searchsorted(ext, f, side="right") - 1, 0, s - 1)
    w = (f - ext[k]) / (ext[k + 1] - ext[k])
    out[np.arange(len(f)), order[k]] = 1.0 - w
    out[np.arange(len(f)), order[(k + 1) % s]] += w
    return out


class Profiles:
    """Radius fields of whitened vectors ``z`` (N, size) at the record depths."""

    def __init__(self, model, depth):
        self.model = model
        self.depth = np.asarray(depth, float)
        self.hat = hat_matrix(model.layout.knots, self.depth)
        fine = np.arange(FINE_ANGLES) * 360.0 / FINE_ANGLES
        self.fine = _angle_weights(model.sector_angles, fine)

    def sector_radius(self, z) -> np.ndarray:
        """(N, n_d, S) radius, m."""
        lay = self.model.layout
        rs = [lay.split(np.asarray(x))[0] for x in np.atleast_2d(z)]
        return self.model.radius * np.exp(np.einsum("dk,nks->nds", self.hat,
                                                    np.asarray(rs, float)))

    def radius_at(self, sector_r, angles_deg) -> np.ndarray:
        """(N, n_d, M) radius at given angles (M,) from (N, n_d, S)."""
        w = _angle_weights(self.model.sector_angles, np.asarray(angles_deg, float))
        return sector_r @ w.T


def _globals(model, z) -> dict:
    lay = model.layout
    out = {}
    for x in np.atleast_2d(z):
        _, v = lay.split(np.asarray(x))
        for k, val in v.items():
            out.setdefault(k, []).append(float(val))
    return {k: np.asarray(v) for k, v in out.items()}


def _anomalies(prof: Profiles, change_map, change_draws, sector_map, sector_draws,
               angles) -> list:
    """Anomalies from the cross-section and sector area changes (module doc)."""
    def significant(value, draws):
        lo, hi = np.percentile(draws, [5.0, 95.0], axis=0)
        return (np.abs(value) >= MIN_CHANGE) & ((lo > 0) | (hi < 0))

    flags = significant(change_map, change_draws) | significant(
        sector_map, sector_draws).any(-1)
    out = []
    depth = prof.depth
    for first, last in runs(flags):
        sl = slice(first, last + 1)
        # The peak: the cross-section's largest change, or a sector's.
        k = first + int(np.argmax(np.abs(sector_map[sl]).max(-1)))
        sign = np.sign(sector_map[k][np.argmax(np.abs(sector_map[k]))])
        half = 0.5 * np.abs(sector_map[k]).max()

        def span(profile_ds):
            """(top, thickness) of the run round k where a (n_d, S) profile's
            change, in the peak's sign, exceeds half the peak; its edges
            interpolated linearly between readings (the head and toe bound it)."""
            level = (sign * profile_ds).max(-1) - half
            lo = hi = k
            while lo > 0 and level[lo - 1] >= 0:
                lo -= 1
            while hi < len(depth) - 1 and level[hi + 1] >= 0:
                hi += 1

            def crossing(inner, outer):
                if outer < 0 or outer >= len(depth) or level[inner] < 0:
                    return float(depth[min(max(outer, 0), len(depth) - 1)])
                w = level[inner] / (level[inner] - level[outer])
                return float(depth[inner] + w * (depth[outer] - depth[inner]))

            top, bottom = crossing(lo, lo - 1), crossing(hi, hi + 1)
            return top, bottom - top

        top, thick = span(sector_map)
        tops, thicks = zip(*(span(d) for d in sector_draws))
        angle_map = _direction(sector_map[k] * sign, angles) % 360.0
        angle_draws = np.array([_direction(d[k] * sign, angles) for d in sector_draws])
        # Unwrapped round the MAP's angle; a spread of half a turn or more (an
        # anomaly all round) has no direction: the interval is the whole circle.
        angle_draws = angle_map + (angle_draws - angle_map + 180.0) % 360.0 - 180.0
        angle = interval(angle_map, angle_draws)
        if angle["high"] - angle["low"] >= 180.0:
            angle = {"value": angle_map, "low": 0.0, "high": 360.0}
        round_ = float(np.mean((sign * sector_map[k]) >= half))
        out.append({"top": interval(top, tops), "thickness": interval(thick, thicks),
                    "area_change": interval(change_map[k], change_draws[:, k]),
                    "angle": angle,
                    "circumference": round_})
    return out


def _direction(weights, angles) -> float:
    """Degrees of the weighted circular mean of the sectors above their mean."""
    w = np.asarray(weights, float)
    w = np.clip(w - w.mean(), 0.0, None)
    if w.sum() <= 0:
        return 0.0
    a = np.radians(angles)
    return float(np.degrees(np.arctan2((w * np.sin(a)).sum(), (w * np.cos(a)).sum())))


def _fields(prof: Profiles, z):
    """(effective radius (N, n_d), cross-section change (N, n_d), sector change
    (N, n_d, S), sector radius (N, n_d, S))."""
    sr = prof.sector_radius(z)
    fine_r = sr @ prof.fine.T
    r_eff = np.sqrt(np.mean(fine_r**2, axis=-1))
    ref = np.median(r_eff, axis=1, keepdims=True)
    change = (r_eff / ref) ** 2 - 1.0
    sector = (sr / ref[..., None]) ** 2 - 1.0
    return r_eff, change, sector, sr


def _cover(prof: Profiles, sr, g) -> np.ndarray:
    """(N, W) mean concrete cover outside each wire, m."""
    m = prof.model
    a = np.radians(m.wires.angles)
    x = g["cage_dx"][:, None] + m.wires.radius * np.cos(a)[None]
    y = g["cage_dy"][:, None] + m.wires.radius * np.sin(a)[None]
    rho, phi = np.hypot(x, y), np.degrees(np.arctan2(y, x))
    out = np.zeros_like(rho)
    for n in range(len(rho)):
        out[n] = prof.radius_at(sr[n][None], phi[n])[0].mean(0) - rho[n]
    return out


def summarise(model, record, z, draws, prediction, linear, chi2, n_data, scale,
              history, seconds) -> TipReport:
    """The ``TipReport`` of an inversion (module docstring)."""
    prof = Profiles(model, record.depth)
    r_map, c_map, s_map, sr_map = (a[0] for a in _fields(prof, z[None]))
    r_d, c_d, s_d, sr_d = _fields(prof, draws)
    angles = np.asarray(model.wires.angles, float)
    anomalies = _anomalies(prof, c_map, c_d, s_map, s_d, model.sector_angles)
    lo, hi = np.percentile(c_d, [5.0, 95.0], axis=0)
    slo, shi = np.percentile(s_d, [5.0, 95.0], axis=0)
    worst = max(float(np.max(np.abs([lo, hi]))), 0.5 * float(np.max(np.abs([slo, shi]))))
    if anomalies:
        verdict = "anomaly"
        summary = (f"{len(anomalies)} anomal{'y' if len(anomalies) == 1 else 'ies'}: "
                   + "; ".join(f"{a['area_change']['value']:+.1%} area at "
                               f"{a['top']['value']:.2f} m" for a in anomalies))
    elif worst <= RULE_OUT:
        verdict = "intact"
        summary = (f"no anomaly: the 90 % band excludes area changes of "
                   f"{RULE_OUT:.0%} at every depth")
    else:
        verdict = "inconclusive"
        summary = (f"no anomaly found, but the records do not rule out a "
                   f"{RULE_OUT:.0%} area change (band up to {worst:.0%})")
    g_map = {k: v[0] for k, v in _globals(model, z[None]).items()}
    g_d = _globals(model, draws)
    cover_map = _cover(prof, sr_map[None], {k: np.array([v]) for k, v in g_map.items()})[0]
    cover_d = _cover(prof, sr_d, g_d)
    cover = [{"wire": name, "angle": float(angles[w]),
              **interval(cover_map[w], cover_d[:, w])}
             for w, name in enumerate(record.wires)]
    mag_d = np.hypot(g_d["cage_dx"], g_d["cage_dy"])
    cage = {"x": interval(g_map["cage_dx"], g_d["cage_dx"]),
            "y": interval(g_map["cage_dy"], g_d["cage_dy"]),
            "magnitude": interval(math.hypot(g_map["cage_dx"], g_map["cage_dy"]), mag_d)}
    params = {k: interval(g_map[k], g_d[k]) for k in g_map
              if not k.startswith("cage_")}
    if "time" in params:
        t = params.pop("time")
        params["time_h"] = {k: v / HOUR for k, v in t.items()}
    params["mean_radius"] = interval(float(np.mean(r_map)), r_d.mean(1))
    data = np.asarray(record.temperature, float)
    fitted = np.asarray(prediction, float).reshape(data.shape)
    ok = np.isfinite(data)
    misfit = float(np.sqrt(np.mean((fitted - data)[ok] ** 2)))
    band = np.percentile(r_d, [5.0, 95.0], axis=0)
    sband = np.percentile(sr_d, [5.0, 95.0], axis=0)
    times = (record.times if record.times is not None
             else np.array([g_map["time"]]))
    notes = [f"{len(history) - 1} Levenberg-Marquardt steps, {model.colours()} "
             f"knot colours; chi^2/n = {chi2 / max(n_data, 1):.2f}"]
    if scale > 1.0:
        notes.append(f"the model fits to {math.sqrt(scale):.2f} x the noise: "
                     "intervals widened by that factor")
    return TipReport(
        verdict=verdict, summary=summary, anomalies=anomalies,
        radius_profile={"depth": prof.depth.tolist(), "radius": r_map.tolist(),
                        "low": band[0].tolist(), "high": band[1].tolist()},
        sectors={"angles": model.sector_angles.tolist(), "depth": prof.depth.tolist(),
                 "radius": sr_map.T.tolist(), "low": sband[0].T.tolist(),
                 "high": sband[1].T.tolist()},
        cover=cover, cage_offset=cage, linear_rule=linear, parameters=params,
        misfit=misfit, seconds=float(seconds),
        records=[{"depth": prof.depth, "times": np.asarray(times, float),
                  "measured": data, "fitted": fitted, "wires": list(record.wires)}],
        notes=notes)
