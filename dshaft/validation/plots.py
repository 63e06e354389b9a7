"""Figures of ``dshaft validate --plots DIR`` (PNG, 120 dpi).

Drawn on ``matplotlib.figure.Figure`` objects, never through ``pyplot``: no GUI
backend is chosen and no global figure state is left behind, so importing this
module changes nothing for a user's own plots. Each function takes the arrays a
case already computed (SI units, times in s unless the axis says otherwise) and
the path of the PNG to write.

* seed Fig. 5.7 (stack energy), 5.8 (top ball against iterations), 5.9 (the
  100-ball chain's accelerations against time and distance);
* the overlap of a Hertz collision against its theoretical duration;
* thermal curves (``xy``) and the shaft's section at its peak temperature.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

DPI = 120


def _axes(figsize: tuple[float, float], tight: bool = True):
    # matplotlib is imported here, by the one function every figure goes through:
    # at module level it cost 0.33 s at the start of every ``dshaft`` command, and
    # only ``dshaft validate --plots`` draws.
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="tight" if tight else None)
    return fig, fig.add_subplot()


def stack_energy(path: Path, times: np.ndarray, energy: Mapping[str, np.ndarray]):
    """Seed Fig. 5.7: kinetic, elastic, gravitational and total energy (J) of the
    9-ball stack against time."""
    fig, ax = _axes((6, 3.5))
    for key in ("kinetic", "elastic", "gravitational", "total"):
        ax.plot(times, energy[key], label=key)
    ax.set(xlabel="time (s)", ylabel="energy (J)", title="Stack energy (seed Fig. 5.7)")
    ax.legend()
    fig.savefig(path, dpi=DPI)


def relaxation(path: Path, curves: Sequence[tuple[np.ndarray, np.ndarray, str]],
               exact_top: float):
    """Seed Fig. 5.8: top-ball height (m) against iteration, one ``(iteration, z,
    label)`` curve per method, with the exact static height as a dashed line."""
    fig, ax = _axes((6, 3.5))
    for iteration, z, label in curves:
        ax.plot(iteration, z, label=label)
    ax.axhline(exact_top, color="k", lw=0.6, ls="--", label="8 - 36 m g / kn")
    ax.set(xlabel="iteration", ylabel="top ball z (m)",
           title="Dynamic relaxation (seed Fig. 5.8)")
    ax.legend()
    fig.savefig(path, dpi=DPI)


def chain_wave(path: Path, times: np.ndarray, acceleration: np.ndarray):
    """Seed Fig. 5.9: vertical acceleration (n_times, 100) of the damped chain, every
    other ball, offset by its distance (m) from the source at the top."""
    fig, ax = _axes((6, 6))
    top = acceleration.shape[1] - 1
    for k in range(top, 0, -2):
        # Each trace normalised to its own peak, so that the attenuated arrivals
        # and the reflection from the fixed bottom stay visible.
        trace = acceleration[:, k] / max(np.max(np.abs(acceleration[:, k])), 1e-30)
        ax.plot(times, (top - k) + 1.6 * trace, lw=0.5, color="k")
    ax.set(xlabel="time (s)", ylabel="receiver distance from source (m)",
           title="1-D P-wave in a 100-ball chain, e = 0.3 (seed Fig. 5.9)\n"
                 "acceleration, each trace normalised")
    fig.savefig(path, dpi=DPI)


def hertz_overlap(path: Path, times: np.ndarray, overlap: np.ndarray, t_c: float):
    """Overlap (um) of a binary Hertz collision against time (us), with the
    theoretical contact duration ``t_c`` (s) as a dashed line."""
    fig, ax = _axes((5, 3.5))
    ax.plot(times * 1e6, overlap * 1e6)
    ax.axvline(t_c * 1e6, ls="--", c="k", label="Hertz theory t_c")
    ax.set_xlabel("time (us)")
    ax.set_ylabel("overlap (um)")
    ax.legend()
    fig.savefig(path, dpi=DPI)


def xy(path: Path, x: np.ndarray, ys: Sequence[np.ndarray], labels: Sequence[str],
       xlabel: str, ylabel: str, ref: tuple[float, float] | None = None,
       hline: float | None = None):
    """Curves ``ys`` against ``x``; ``ref`` an (x, y) reference point drawn as a
    cross, ``hline`` a limit (C) drawn as a dashed red line."""
    fig, ax = _axes((6, 4), tight=False)
    for y, label in zip(ys, labels):
        ax.plot(x, y, label=label)
    if ref is not None:
        ax.plot(*ref, "kx", label="reference")
    if hline is not None:
        ax.axhline(hline, color="r", ls="--", label=f"{hline:g} C limit")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.legend()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")


def shaft_section(path: Path, position: np.ndarray, temperature: np.ndarray,
                  radius: float, peak_time_h: float):
    """Temperature (C) of the nodes at ``position`` (n, 3) m of a section through
    the shaft's axis at its peak, with the shaft's ``radius`` (m) marked."""
    fig, ax = _axes((4, 7), tight=False)
    sc = ax.scatter(position[:, 0], position[:, 2], c=temperature, s=8,
                    cmap="inferno", marker="s")
    ax.axvline(radius, color="w", lw=0.8)
    fig.colorbar(sc, ax=ax, label="temperature (C)")
    ax.set(xlabel="r (m)", ylabel="z (m)",
           title=f"section at peak, t = {peak_time_h:.0f} h")
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
