"""Figures of a TIP inversion ``TipReport`` (``dshaft invert tip ... --plots DIR``;
PNG, 120 dpi).

``plot_tip_report(report, directory, diameter=None, cage_diameter=None)`` writes

- ``radius.png``: the effective radius ``sqrt(A / pi)`` against depth with its
  90 % band, the nominal radius (when ``diameter`` is given) and the linear rule's
  radius; each anomaly's extent shaded;
- ``sectors.png``: per sector, the radius against depth (with its band), and a
  depth x angle map of the radius's change from the nominal one (from the
  sectors' median without ``diameter``), in %;
- ``temperatures.png``: per record and time (at most ``MAX_PANELS``, evenly
  picked), the measured readings (dots) and the fitted temperatures (lines) of
  every wire against depth, and below them their residual;
- ``cross_section.png``: a plan sketch, the nominal circle, the fitted section
  (the sectors' radii averaged over depth, and at the depth of the smallest
  effective radius), the cage at its fitted offset with its wires, the linear
  rule's cage centre; beside it the cover per wire, ours against the rule's.

Angles are degrees counter-clockwise from +x, the frame of the wires' angles and of
``cage_offset``'s x and y. A wire sits on the cage, ``cage_diameter / 2`` from the
cage's centre; without ``cage_diameter`` that distance is taken from the report
itself, as the section's radius at the wire's angle less its cover (the cover is
measured outward from the wire). Numbers a report loaded from JSON holds as
``None`` (non-finite) are drawn as gaps. Drawn as ``inverse.plots`` does, on Agg
``Figure`` objects (no display, no pyplot state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inverse.plots import DPI, _figure, _note

MAX_PANELS = 4  # record-times drawn in temperatures.png
ANOMALY_COLOUR = "tab:red"
RULE_COLOUR = "tab:orange"
NAMES = ("radius.png", "sectors.png", "temperatures.png", "cross_section.png")


def plot_tip_report(report, directory, diameter: float | None = None,
                    cage_diameter: float | None = None) -> list[Path]:
    """Write ``NAMES`` (module docstring) of an ``inverse.report.TipReport`` into
    ``directory`` (made if missing); their paths. diameter, cage_diameter: the
    shaft's nominal and the cage's diameters, m, where known."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = [directory / name for name in NAMES]
    nominal = None if diameter is None else diameter / 2.0
    plot_radius(report, paths[0], nominal)
    plot_sectors(report, paths[1], nominal)
    plot_temperatures(report, paths[2])
    plot_cross_section(report, paths[3], nominal,
                       None if cage_diameter is None else cage_diameter / 2.0)
    return paths


def _floats(values) -> np.ndarray:
    """A list that may hold None (null) as floats with NaN."""
    return np.asarray([np.nan if v is None else v for v in np.ravel(values)],
                      float).reshape(np.shape(values))


def _depth_axis(ax, depth) -> None:
    ax.set_ylim(float(np.nanmax(depth)), float(np.nanmin(depth)))
    ax.set_ylabel("depth (m)")


def _shade_anomalies(ax, anomalies) -> None:
    for k, a in enumerate(anomalies):
        top, h = a["top"]["value"], a["thickness"]["value"]
        ax.axhspan(top, top + h, color=ANOMALY_COLOUR, alpha=0.12, lw=0,
                   label="anomaly" if k == 0 else None)


def plot_radius(report, path, nominal: float | None = None) -> Path:
    """``radius.png`` (module docstring), radii in mm."""
    fig, axes = _figure((5, 7))
    ax = axes[0, 0]
    profile = report.radius_profile
    if not profile or not len(profile.get("depth", [])):
        _note(ax, "no radius profile in this report")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    depth = _floats(profile["depth"])
    ax.fill_betweenx(depth, 1e3 * _floats(profile["low"]),
                     1e3 * _floats(profile["high"]), color="C0", alpha=0.25, lw=0,
                     label="90 % band")
    ax.plot(1e3 * _floats(profile["radius"]), depth, color="C0",
            label="effective radius")
    rule = (report.linear_rule or {}).get("radius_profile") or {}
    if len(rule.get("depth", [])):
        ax.plot(1e3 * _floats(rule["radius"]), _floats(rule["depth"]), color=RULE_COLOUR,
                ls="--", lw=1.0, label="linear rule")
    if nominal is not None:
        ax.axvline(1e3 * nominal, color="k", lw=0.8, ls=":",
                   label=f"nominal {1e3 * nominal:.0f} mm")
    _shade_anomalies(ax, report.anomalies)
    _depth_axis(ax, depth)
    ax.set(xlabel="radius (mm)", title=f"{report.verdict}: effective radius")
    ax.legend(fontsize=8, loc="lower left")
    fig.savefig(path, dpi=DPI)
    return Path(path)


def plot_sectors(report, path, nominal: float | None = None) -> Path:
    """``sectors.png`` (module docstring)."""
    fig, axes = _figure((11, 7), 1, 2)
    sectors = report.sectors
    if not sectors or not len(sectors.get("angles", [])):
        _note(axes[0, 0], "no sector profiles in this report")
        _note(axes[0, 1], "")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    angles = _floats(sectors["angles"])
    depth = _floats(sectors["depth"])
    radius, low, high = (_floats(sectors[k]) for k in ("radius", "low", "high"))
    ax = axes[0, 0]
    for j, angle in enumerate(angles):
        ax.fill_betweenx(depth, 1e3 * low[j], 1e3 * high[j], color=f"C{j % 10}",
                         alpha=0.12, lw=0)
        ax.plot(1e3 * radius[j], depth, color=f"C{j % 10}", lw=1.0,
                label=f"{angle:.0f} deg")
    if nominal is not None:
        ax.axvline(1e3 * nominal, color="k", lw=0.8, ls=":", label="nominal")
    _depth_axis(ax, depth)
    ax.set(xlabel="radius (mm)", title="radius per sector (90 % bands)")
    ax.legend(fontsize=7, loc="lower left", ncol=2)
    # The map: sectors sorted by angle, each cell centred on its sector's angle.
    ax = axes[0, 1]
    order = np.argsort(angles)
    reference = nominal if nominal is not None else float(np.nanmedian(radius))
    change = 100.0 * (radius[order] / reference - 1.0)
    limit = max(float(np.nanmax(np.abs(change))) if np.isfinite(change).any()
                else 0.0, 1.0)
    mesh = ax.pcolormesh(_edges(angles[order], period=360.0), _edges(depth),
                         change.T, cmap="RdBu", vmin=-limit, vmax=limit,
                         shading="flat")
    fig.colorbar(mesh, ax=ax, label="radius change (%) from "
                 + ("nominal" if nominal is not None else "the median"))
    _depth_axis(ax, depth)
    ax.set_xticks(angles[order])
    ax.set(xlabel="angle (deg)", title="radius against depth and angle")
    fig.savefig(path, dpi=DPI)
    return Path(path)


def _edges(centres: np.ndarray, period: float | None = None) -> np.ndarray:
    """Cell edges midway between sorted centres; the outer edges mirror the inner
    ones, or, with ``period``, close the circle."""
    c = np.asarray(centres, float)
    if c.size == 1:
        half = 0.5 * (period if period is not None else 1.0)
        return np.array([c[0] - half, c[0] + half])
    mid = 0.5 * (c[1:] + c[:-1])
    if period is not None:
        gap = 0.5 * (c[0] + period - c[-1])
        return np.concatenate([[c[0] - gap], mid, [c[-1] + gap]])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _record_times(report) -> list:
    """(record index, time index) pairs to draw, at most ``MAX_PANELS``, evenly
    spread over all record-times."""
    pairs = [(k, t) for k, rec in enumerate(report.records)
             for t in range(np.shape(rec["measured"])[0])]
    if len(pairs) <= MAX_PANELS:
        return pairs
    pick = np.unique(np.round(np.linspace(0, len(pairs) - 1, MAX_PANELS)).astype(int))
    return [pairs[i] for i in pick]


def plot_temperatures(report, path) -> Path:
    """``temperatures.png`` (module docstring)."""
    pairs = _record_times(report)
    if not pairs:
        fig, axes = _figure((6, 2))
        _note(axes[0, 0], "no records in this report")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    # One column per record-time: the temperatures above, the residual below.
    fig, axes = _figure((max(3.6 * len(pairs) + 0.6, 6.0), 10), 2, len(pairs))
    for column, (k, t) in enumerate(pairs):
        rec = report.records[k]
        depth = _floats(rec["depth"])
        measured, fitted = (_floats(rec[name])[t] for name in ("measured", "fitted"))
        wires = list(rec.get("wires") or [f"wire {j + 1}"
                                          for j in range(measured.shape[1])])
        times = rec.get("times")
        when = (f"{_floats(times)[t] / 3600.0:.1f} h" if times is not None
                else "time fitted")
        top, bottom = axes[0, column], axes[1, column]
        for j, wire in enumerate(wires):
            colour = f"C{j % 10}"
            top.plot(measured[:, j], depth, ".", ms=3, color=colour, label=wire)
            top.plot(fitted[:, j], depth, "-", lw=1.0, color=colour)
            bottom.plot(measured[:, j] - fitted[:, j], depth, ".-", ms=3, lw=0.6,
                        color=colour)
        bottom.axvline(0.0, color="k", lw=0.5)
        for ax in (top, bottom):
            _shade_anomalies(ax, report.anomalies)
            _depth_axis(ax, depth)
        top.set(xlabel="temperature (C)", title=f"record {k + 1}, {when}")
        bottom.set(xlabel="measured - fitted (C)", title="residual")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    misfit = "" if report.misfit is None else f", rms misfit {report.misfit:.3f} C"
    fig.suptitle(f"measured (dots) and fitted (lines) temperatures{misfit}",
                 fontsize=10)
    fig.savefig(path, dpi=DPI)
    return Path(path)


def _section(report):
    """(angles deg, mean radius over depth, radius at the smallest effective
    radius's depth, that depth) of the sectors, or None."""
    sectors = report.sectors
    if not sectors or not len(sectors.get("angles", [])):
        return None
    angles = _floats(sectors["angles"])
    radius = _floats(sectors["radius"])
    mean = np.nanmean(radius, axis=1)
    depth = _floats(sectors["depth"])
    effective = np.sqrt(np.nanmean(radius**2, axis=0))
    k = int(np.nanargmin(effective)) if np.isfinite(effective).any() else 0
    return angles, mean, radius[:, k], float(depth[k])


def _around(angles, radius, at) -> np.ndarray:
    """The section's radius at angles ``at`` (deg), linear in angle, periodic."""
    return np.interp(np.asarray(at, float) % 360.0, np.asarray(angles) % 360.0,
                     radius, period=360.0)


def _value(q, default=0.0) -> float:
    v = None if not q else q.get("value")
    return default if v is None else float(v)


def plot_cross_section(report, path, nominal: float | None = None,
                       cage_radius: float | None = None) -> Path:
    """``cross_section.png`` (module docstring), lengths in mm."""
    fig, axes = _figure((14, 5.5), 1, 2)
    ax = axes[0, 0]
    theta = np.linspace(0.0, 360.0, 361)
    rad = np.radians(theta)
    section = _section(report)
    if nominal is not None:
        ax.plot(1e3 * nominal * np.cos(rad), 1e3 * nominal * np.sin(rad), "k:",
                lw=0.9, label="nominal")
    if section is not None:
        angles, mean, narrow, at = section
        for r, style, label in ((mean, "-", "fitted, mean over depth"),
                                (narrow, "--", f"fitted at {at:.2f} m")):
            ring = 1e3 * _around(angles, r, theta)
            ax.plot(ring * np.cos(rad), ring * np.sin(rad), style, color="C0", lw=1.2,
                    label=label)
    offset = report.cage_offset or {}
    centre = np.array([_value(offset.get("x")), _value(offset.get("y"))])
    cover = report.cover or []
    wire_angles = _floats([c["angle"] for c in cover]) if cover else np.zeros(0)
    if cage_radius is None and section is not None and cover:
        cage_radius = float(np.nanmean(
            _around(section[0], section[1], wire_angles)
            - _floats([c["value"] for c in cover])))
    if cage_radius is not None and np.isfinite(cage_radius):
        ax.plot(1e3 * (centre[0] + cage_radius * np.cos(rad)),
                1e3 * (centre[1] + cage_radius * np.sin(rad)), color="C2", lw=1.0,
                label="cage (fitted offset)")
        for c, a in zip(cover, np.radians(wire_angles)):
            xy = 1e3 * (centre + cage_radius * np.array([np.cos(a), np.sin(a)]))
            ax.plot(*xy, "o", color="C2", ms=5)
            ax.annotate(f"{c['wire']}\n{_mm(c['value'])}", xy, fontsize=7,
                        xytext=(6 * np.cos(a), 6 * np.sin(a)),
                        textcoords="offset points",
                        ha="left" if np.cos(a) >= 0 else "right", va="center")
    ax.plot(*(1e3 * centre), "+", color="C2", ms=10,
            label=f"cage centre, offset {_mm(_value(offset.get('magnitude')))}")
    rule = (report.linear_rule or {}).get("cage_offset") or {}
    if rule:
        ax.plot(1e3 * _value(rule.get("x")), 1e3 * _value(rule.get("y")), "x",
                color=RULE_COLOUR, ms=8, label="linear rule's cage centre")
    ax.plot(0.0, 0.0, "k.", ms=3)
    ax.set_aspect("equal")
    ax.set(xlabel="x (mm)", ylabel="y (mm)", title="cross-section (plan)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    _plot_cover(axes[0, 1], report)
    fig.savefig(path, dpi=DPI)
    return Path(path)


def _mm(value) -> str:
    return "-" if value is None or not np.isfinite(value) else f"{1e3 * value:.0f} mm"


def _plot_cover(ax, report) -> None:
    """Cover per wire with its 90 % interval, beside the linear rule's."""
    cover = report.cover or []
    if not cover:
        _note(ax, "no cover in this report")
        return
    theirs = {c["wire"]: c for c in (report.linear_rule or {}).get("cover", [])}
    x = np.arange(len(cover))
    for shift, entries, colour, label in (
            (-0.18, cover, "C0", "ours (90 %)"),
            (0.18, [theirs.get(c["wire"]) for c in cover], RULE_COLOUR, "linear rule")):
        present = [e is not None for e in entries]
        if not any(present):
            continue
        value, low, high = (1e3 * _floats([e[k] if e else None for e in entries])
                            for k in ("value", "low", "high"))
        ax.errorbar(x + shift, value, yerr=np.abs([value - low, high - value]),
                    fmt="o", color=colour, capsize=3, label=label)
    ax.set_xticks(x, [f"{c['wire']}\n{_floats([c['angle']])[0]:.0f} deg"
                      for c in cover], fontsize=7)
    ax.set_xlim(-0.5, len(cover) - 0.5)
    ax.set(ylabel="cover (mm)", title="concrete cover outside each wire")
    ax.legend(fontsize=8)
