"""Figures of an inversion ``Report`` (``dshaft invert ... --plots DIR``; PNG, 120 dpi).

``plot_report(report, directory)`` writes

- ``records.png``: per record, the measured and fitted head velocity against
  depth ``z = c (t - t_peak) / 2`` (c the fitted wave speed, t_peak the first
  pulse's peak, so an echo's peak sits at its reflector's depth), raw and
  exponentially amplified as PIT software plots it, ``v(t) exp((t - t_peak) /
  t_amp)`` with ``t_amp`` chosen so the toe echo is amplified ``TOE_GAIN`` times;
  the toe (its 90 % interval shaded) and the defects are marked;
- ``profile.png``: the impedance over the nominal one against depth, with its
  90 % band;
- ``posterior.png``: per defect, the posterior draws of its top and area ratio,
  with the 90 % intervals and the optimum; a note when no defect is reported.

Drawn on ``matplotlib.figure.Figure`` objects with the Agg canvas, never through
``pyplot``: matplotlib is imported only when a figure is drawn, no display is
needed and no global figure state is left behind.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from inverse.records import Record, first_arrival

DPI = 120
TOE_GAIN = 15.0  # the amplification at the toe echo (PIT practice: 10-20)
MAX_POINTS = 2000  # posterior draws drawn per defect
DEFECT_COLOUR = "tab:red"
TOE_COLOUR = "0.5"


def plot_report(report, directory) -> list[Path]:
    """Write ``records.png``, ``profile.png`` and ``posterior.png`` of an
    ``inverse.report.Report`` into ``directory`` (made if missing); their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = [directory / name for name in ("records.png", "profile.png",
                                           "posterior.png")]
    plot_records(report, paths[0])
    plot_profile(report, paths[1])
    plot_posterior(report, paths[2])
    return paths


def _figure(figsize: tuple[float, float], rows: int = 1, columns: int = 1):
    # Imported here: only drawing needs matplotlib, and the Agg canvas needs no
    # display.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, columns, squeeze=False)
    return fig, axes


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes,
            fontsize=12)
    ax.set_axis_off()


def _mark_shaft(ax, report) -> None:
    """The toe (value and 90 % interval) and each defect's extent, on a depth axis."""
    toe = report.length
    ax.axvspan(toe["low"], toe["high"], color=TOE_COLOUR, alpha=0.15, lw=0)
    ax.axvline(toe["value"], color=TOE_COLOUR, ls="--", lw=1.0,
               label=f"toe {toe['value']:.2f} m")
    for d in report.defects:
        top, h = d["top"]["value"], d["thickness"]["value"]
        ax.axvspan(top, top + h, color=DEFECT_COLOUR, alpha=0.15, lw=0)
        ax.axvline(top, color=DEFECT_COLOUR, ls=":", lw=1.0,
                   label=f"{d['kind']} {top:.2f} m")


def plot_records(report, path) -> Path:
    """``records.png`` (module docstring): one row per record, raw | amplified."""
    if not report.records:
        fig, axes = _figure((6, 2))
        _note(axes[0, 0], "no records in this report")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    c = report.wave_speed["value"]
    t_toe = 2.0 * report.length["value"] / c
    t_amp = t_toe / math.log(TOE_GAIN)
    rows = len(report.records)
    fig, axes = _figure((11, 2.8 * rows + 0.4), rows, 2)
    for k, rec in enumerate(report.records):
        times = np.asarray(rec["times"])
        measured = np.asarray(rec["measured"]).reshape(times.size, -1)
        fitted = np.asarray(rec["fitted"]).reshape(times.size, -1)
        t_peak = first_arrival(Record(times=times, velocity=measured))["peak_time"]
        depth = c * (times - t_peak) / 2.0
        gain = np.exp(np.clip(times - t_peak, 0.0, None) / t_amp)[:, None]
        amplified = (f"amplified x exp(t / {t_amp * 1e3:.2f} ms), "
                     f"{TOE_GAIN:.0f}x at the toe")
        for ax, scale, what in ((axes[k, 0], np.ones_like(gain), "raw"),
                                (axes[k, 1], gain, amplified)):
            for j in range(measured.shape[1]):
                sensor = f" {j + 1}" if measured.shape[1] > 1 else ""
                ax.plot(depth, 1e3 * scale[:, 0] * measured[:, j], lw=0.9,
                        color=f"C{2 * j}", label=f"measured{sensor}")
                ax.plot(depth, 1e3 * scale[:, 0] * fitted[:, j], lw=0.9, ls="--",
                        color=f"C{2 * j + 1}", label=f"fitted{sensor}")
            _mark_shaft(ax, report)
            ax.axhline(0.0, color="k", lw=0.4)
            ax.set(xlabel=f"depth (m) = c t / 2, c = {c:.0f} m/s",
                   ylabel="head velocity (mm/s)", title=f"record {k + 1}: {what}")
            ax.secondary_xaxis("top", functions=(lambda z: 2e3 * z / c,
                                                 lambda ms: ms * c / 2e3)
                               ).set_xlabel("time after the first peak (ms)")
        axes[k, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{report.verdict}: {report.summary}", fontsize=10)
    fig.savefig(path, dpi=DPI)
    return Path(path)


def plot_profile(report, path) -> Path:
    """``profile.png``: impedance over nominal against depth, 90 % band."""
    fig, axes = _figure((4.5, 6))
    ax = axes[0, 0]
    profile = report.profile
    if not profile:
        _note(ax, "no impedance profile in this report")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    depth = np.asarray(profile["depth"])
    ax.fill_betweenx(depth, profile["low"], profile["high"], color="C0", alpha=0.25,
                     lw=0, label="90 % band")
    ax.plot(profile["value"], depth, color="C0", label="optimum")
    ax.axvline(1.0, color="k", lw=0.5, ls=":")
    toe = report.length
    ax.axhspan(toe["low"], toe["high"], color=TOE_COLOUR, alpha=0.15, lw=0)
    ax.axhline(toe["value"], color=TOE_COLOUR, ls="--", lw=1.0,
               label=f"toe {toe['value']:.2f} m")
    ax.set_ylim(depth.max(), depth.min())
    ax.set(xlabel="impedance / nominal", ylabel="depth (m)",
           title=f"impedance profile ({report.model})")
    ax.legend(fontsize=8, loc="lower left")
    fig.savefig(path, dpi=DPI)
    return Path(path)


def plot_posterior(report, path) -> Path:
    """``posterior.png``: per defect, draws of (top, area ratio) with the 90 %
    intervals (dashed) and the optimum (a cross)."""
    n = len(report.defects)
    fig, axes = _figure((4.5 * max(n, 1), 4), 1, max(n, 1))
    if n == 0:
        _note(axes[0, 0], f"no defect reported\n(verdict: {report.verdict})")
        fig.savefig(path, dpi=DPI)
        return Path(path)
    for j, (ax, d) in enumerate(zip(axes[0], report.defects)):
        if j < len(report.samples):
            draws = report.samples[j]
            top = np.asarray(draws["top"])[:MAX_POINTS]
            ratio = np.asarray(draws["area_ratio"])[:MAX_POINTS]
            ax.scatter(top, ratio, s=3, alpha=0.25, color="C0", lw=0,
                       label=f"posterior draws ({top.size})")
        for value in (d["top"]["low"], d["top"]["high"]):
            ax.axvline(value, color="C1", ls="--", lw=0.9)
        for value in (d["area_ratio"]["low"], d["area_ratio"]["high"]):
            ax.axhline(value, color="C1", ls="--", lw=0.9)
        ax.plot(d["top"]["value"], d["area_ratio"]["value"], "x", color="k", ms=9,
                label="optimum")
        ax.axhline(1.0, color="k", lw=0.5, ls=":")
        ax.set(xlabel="top (m)", ylabel="area ratio",
               title=(f"{d['kind']}: top {d['top']['value']:.2f} "
                      f"[{d['top']['low']:.2f}, {d['top']['high']:.2f}] m\n"
                      f"area ratio {d['area_ratio']['value']:.2f} "
                      f"[{d['area_ratio']['low']:.2f}, {d['area_ratio']['high']:.2f}]"))
        ax.legend(fontsize=7, loc="best")
    fig.savefig(path, dpi=DPI)
    return Path(path)
